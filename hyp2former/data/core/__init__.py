"""The detectron2 side of every dataset: putting a registration in the catalogs (:mod:`.panoptic`),
the one registration call for an open-world dataset (:mod:`.openworld`), description files named by
a config (:mod:`.description`) and the catalog checks (:mod:`.catalog_check`). The files, their
reading and the registrations themselves are :mod:`hyp2former_data` (no torch). It imports no
dataset family."""
