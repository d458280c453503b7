"""Training entry points: ``fourcnet train cmtp|reg|mpn|cn|aem|taem``."""
