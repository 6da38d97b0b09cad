"""The training machinery every algorithm shares: components, the one update, cells, the loop, run folders."""
