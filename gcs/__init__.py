"""The ground-control process. Never imports sim/: it flies whatever speaks the protocol."""
