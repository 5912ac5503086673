"""The semantic map: a typed API over an RDF graph, SHACL-checked on every write."""

from knowledge.namespaces import ARTIMAP, DATA, GRAPH, KNOWROB, SOMA

__all__ = ["ARTIMAP", "DATA", "GRAPH", "KNOWROB", "SOMA"]
