"""Certificates and their independent checking (trusts neither the engines nor the encodings)."""
