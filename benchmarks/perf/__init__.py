"""Performance measurement: env and training throughput, the plain-PyTorch reference update, cost curves."""
