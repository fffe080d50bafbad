# iso-harmonic (seed eq. 13): Tr M, a smoothness penalty (a constant map minimizes it).
# target: which map is regularized: decoder (eq. 10), encoder (eq. 8, on the encoder mean) or both.
# Coefficients are the seed's Table 1 (nu_d, nu_e); sampling: data | mixup | box.
kind: harmonic
target: decoder
decoder_coeff: 1.0e-4
encoder_coeff: 1.0e-3
sampling: data
