"""SeamGPT (Li et al. 2025) as ArtUV reproduced it.

``tokens``: seams as token sequences (numpy only); the model and the seam provider live beside it.
"""
