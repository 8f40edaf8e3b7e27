"""Certificates and their independent checking (trusts neither the engines nor the encodings)."""

from anyorder.proofs.check import CheckLimits, CheckReport, check_certificate

__all__ = ["CheckLimits", "CheckReport", "check_certificate"]
