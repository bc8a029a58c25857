"""Speed and memory benchmarks: they print their figures (env steps, resets, decisions, Transporter training)."""
