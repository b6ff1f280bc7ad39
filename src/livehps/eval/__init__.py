"""Evaluation: the paper's metrics (standard and LiveHPS-code-compatible definitions)."""
