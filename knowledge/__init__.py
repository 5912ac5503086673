"""The semantic map: a typed API over an RDF graph, SHACL-checked on every write."""

__all__: list[str] = []
