"""Warp kernels of the humanoid simulator (installed as ``warp_physdiff.kernels``). Only ``warp_physdiff.sim`` calls them."""
