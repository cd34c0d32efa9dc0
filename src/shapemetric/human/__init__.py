"""Human shape and pose priors (thesis ch. 6): body and pose data, auto-encoders, latent GANs.

Data handling (BVH, skeletons, body sets) needs only numpy/scipy; the models need the
optional ``torch`` extra and are imported from their own modules.
"""
