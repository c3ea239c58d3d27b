scan: [n_beams: 90
