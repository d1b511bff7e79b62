"""Ground split (Patchwork++) and ground clustering (fuzzy c-means on intensity distributions)."""
