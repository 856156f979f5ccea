"""policy: the paper's Transformer control policy (Pix2Seq-style control tokens).

Not implemented yet: this package is reserved for the policy issue (it needs torch, installed
with the ``policy`` extra, and the simulator's recorded demonstrations). Nothing here is
imported by the core packages.
"""

__all__: list[str] = []
