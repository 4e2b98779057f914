"""Analysis of an engine with its delays exact or approximated: gains, the finite system,
exact characteristic roots, the classified spectrum.  Functions of an
:class:`~selector.model.Engine` and a selection map ``{delay or Link: approximant}``."""
