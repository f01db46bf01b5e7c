"""Stage 7, files: what a result file holds and how the rest is derived from it
(:mod:`~jghks.files.contents`), the batch store (:mod:`~jghks.files.store`), exports for
viewers (:mod:`~jghks.files.exports`: VTU, PLY) and atomic writes
(:mod:`~jghks.files.atomic`: no half-written file)."""
