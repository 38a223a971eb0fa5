"""warp_physdiff.diffusion"""
