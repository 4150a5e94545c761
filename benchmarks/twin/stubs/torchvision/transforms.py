"""``transforms`` is imported (as ``T``) by the authors' utils but not used by their agents."""
