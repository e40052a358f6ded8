"""MAGIC: Modulated Asymmetric Games for Interactive Control. Core modules, one per paper concept."""
