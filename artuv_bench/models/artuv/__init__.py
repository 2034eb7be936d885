"""The ArtUV parameterization network: features, model, losses, data, training and the method."""
