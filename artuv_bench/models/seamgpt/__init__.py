"""SeamGPT (Li et al. 2025) as ArtUV reproduced it.

``tokens``: seams as token sequences (numpy only); ``model``: the network; ``data``: the artist seams of
curated objects, augmented; ``weights``: configs and checkpoints; ``train``: the loop; ``provider``: the
seam provider.
"""
