"""Reports built from the kit's own outputs: metrics.json, Table II, Figure 5."""
