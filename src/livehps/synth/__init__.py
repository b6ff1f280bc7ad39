"""NoiseMotion-style synthesis: one sequence composed and ray-cast (``compose``), the runs that
write splits with worker processes and shards (``run``), and the split file format they write and
everything else reads (``storage``)."""
