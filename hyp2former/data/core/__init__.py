"""The format core of every dataset: COCO panoptic JSON / PNG reading (:mod:`.panoptic`), the
category lists and the unknown classes (:mod:`.categories`), the one registration call and its
metadata (:mod:`.openworld`), description files (:mod:`.description`) and the catalog checks
(:mod:`.catalog_check`). It imports no dataset family and no tool."""
