"""Certificates and their independent checking (trusts neither the engines nor the encodings).

The checker's names are loaded on first use, so that reading a certificate (or refusing a file that is none) does
not pay for the geometry libraries the checker needs only once it runs.
"""

from __future__ import annotations

from typing import Any

__all__ = ["CheckLimits", "CheckReport", "check_certificate"]


def __getattr__(name: str) -> Any:
    if name in __all__:
        from anyorder.proofs import check

        return getattr(check, name)
    raise AttributeError(f"module 'anyorder.proofs' has no attribute {name!r}")
