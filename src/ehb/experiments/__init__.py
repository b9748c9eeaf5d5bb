"""Experiments that regenerate the paper's figures on the built-in plant."""
