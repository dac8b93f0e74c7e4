"""GLSO's graph VAE (tree encoder, DFS tree decoder, property predictor), its training and evaluation."""
