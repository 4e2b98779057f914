"""Output: text tables (:mod:`.report`), figures (:mod:`.plots`), the design-review document
(:mod:`.document`).  They format and draw what the library computed."""
