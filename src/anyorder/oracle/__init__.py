"""The geometric offline packing oracle (Offline-Pack) and its physics; no SAT here."""
