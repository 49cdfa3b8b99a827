"""The format core of every dataset: COCO panoptic JSON / PNG reading (:mod:`.panoptic`), the one
registration call and its metadata (:mod:`.openworld`), description files (:mod:`.description`)
and the catalog checks (:mod:`.catalog_check`); the category lists and the unknown classes are
:mod:`hyp2former_data.categories` (no torch). It imports no dataset family and no tool."""
