"""The named queries, as SPARQL with parameter variables (never formatted into the text).

The texts are shaped for Oxigraph's planner (measured at 10,000 objects, see
``benchmarks/kb.py``): "no such episode" is an ``OPTIONAL`` + ``FILTER (!BOUND(...))`` when
a kitchen is bound (``FILTER NOT EXISTS`` is evaluated per row and is ~100x slower; MINUS
joins by hash over every episode) and MINUS over the whole map; "latest episode" is "no
later episode" rather than a ``MAX`` subquery; kitchen-scoped queries start from
``am:inKitchen`` (whose domain is ``am:ArticulatedObject``) instead of joining the type of
every object. The list queries do not sort: ``ORDER BY`` on IRIs cost Oxigraph most of the
time of these queries (it compares decoded strings), so ``SemanticMap`` sorts in Python
and planners running the texts themselves get rows in no particular order.

Each query names its parameters and projects them (Oxigraph substitutes only projected
variables); ``SemanticMap`` binds them through the store: Oxigraph
substitutes them (SEP-0007), a remote store gets them as a VALUES block at the
``#BINDINGS`` marker. Planners may run these texts themselves with the same bindings.
"""

from __future__ import annotations

__all__ = ["NAMED_QUERIES"]

PREFIX = "PREFIX am: <https://w3id.org/artimap#>\n"

#: Parameter ``?px ?py ?pz`` (xsd:double, metres) and ``?frame`` (string).
NEAREST_OBJECT = (
    PREFIX
    + """SELECT ?object ?d2 ?px ?py ?pz ?frame WHERE {
  #BINDINGS
  ?object a am:ArticulatedObject ; am:hasPose ?pose .
  ?pose am:frame ?frame ; am:x ?x ; am:y ?y ; am:z ?z .
  BIND ((?x - ?px) * (?x - ?px) + (?y - ?py) * (?y - ?py) + (?z - ?pz) * (?z - ?pz) AS ?d2)
} ORDER BY ?d2 ?object LIMIT 1"""
)

#: Parameter ``?object`` (IRI).
HANDLE_OF = (
    PREFIX
    + """SELECT ?object ?handle ?kind ?specular ?length ?frame ?x ?y ?z ?qx ?qy ?qz ?qw WHERE {
  #BINDINGS
  ?object am:hasHandle ?handle .
  OPTIONAL { ?handle a ?kind . FILTER (?kind IN (am:BarHandle, am:KnobHandle, am:LeverHandle)) }
  OPTIONAL { ?handle am:specular ?specular }
  OPTIONAL { ?handle am:handleLength ?length }
  OPTIONAL { ?handle am:hasPose/am:frame ?frame }
  OPTIONAL { ?handle am:hasPose/am:x ?x }
  OPTIONAL { ?handle am:hasPose/am:y ?y }
  OPTIONAL { ?handle am:hasPose/am:z ?z }
  OPTIONAL { ?handle am:hasPose/am:qx ?qx }
  OPTIONAL { ?handle am:hasPose/am:qy ?qy }
  OPTIONAL { ?handle am:hasPose/am:qz ?qz }
  OPTIONAL { ?handle am:hasPose/am:qw ?qw }
} ORDER BY ?handle"""
)

#: Parameter ``?object`` (IRI).
CURRENT_MODEL = (
    PREFIX
    + """SELECT ?object ?model ?kind ?source ?min ?max WHERE {
  #BINDINGS
  ?object am:hasModel ?model .
  ?model a ?kind ; am:modelSource ?source .
  FILTER (?kind IN (am:RigidModel, am:PrismaticModel, am:RevoluteModel))
  OPTIONAL { ?model am:hasConfigurationRange/am:configurationMin ?min }
  OPTIONAL { ?model am:hasConfigurationRange/am:configurationMax ?max }
}"""
)

_OPENED = """MINUS {
    ?episode am:actedOn ?object ; am:outcome am:Succeeded ; am:action ?action .
    FILTER (?action IN (am:Explore, am:Open, am:Teach, am:Traverse))
  }"""

#: No parameters. An object counts as opened once an explore, open, teach or traverse
#: episode on it succeeded.
NEVER_OPENED = (
    PREFIX
    + """SELECT ?object WHERE {
  ?object a am:ArticulatedObject .
  """
    + _OPENED
    + """
}"""
)

#: Parameter ``?kitchen`` (IRI).
NEVER_OPENED_IN_KITCHEN = (
    PREFIX
    + """SELECT ?object ?kitchen WHERE {
  #BINDINGS
  ?object am:inKitchen ?kitchen .
  OPTIONAL {
    ?episode am:actedOn ?object ; am:outcome am:Succeeded ; am:action ?action .
    FILTER (?action IN (am:Explore, am:Open, am:Teach, am:Traverse))
  }
  FILTER (!BOUND(?episode))
}"""
)

_LAST_FAILED = """?episode am:actedOn ?object ; am:outcome am:Failed ; am:startTime ?start ;
    am:endTime ?end .
  OPTIONAL { ?later am:actedOn ?object ; am:startTime ?s2 . FILTER (?s2 > ?start) }
  FILTER (!BOUND(?later))
  OPTIONAL { ?episode am:failureMode ?mode }"""

#: No parameters: objects whose latest episode (by start time) failed, with the mode.
#: (Two episodes starting at the same instant both count as latest.)
LAST_ATTEMPT_FAILED = (
    PREFIX
    + """SELECT ?object ?episode ?mode ?end WHERE {
  """
    + _LAST_FAILED
    + """
}"""
)

#: Parameter ``?kitchen`` (IRI).
LAST_ATTEMPT_FAILED_IN_KITCHEN = (
    PREFIX
    + """SELECT ?object ?episode ?mode ?end ?kitchen WHERE {
  #BINDINGS
  ?object am:inKitchen ?kitchen .
  """
    + _LAST_FAILED
    + """
}"""
)

#: Parameter ``?class`` (the kind's class IRI, e.g. am:Drawer).
OBJECTS_BY_KIND = (
    PREFIX
    + """SELECT ?object ?class WHERE {
  #BINDINGS
  ?object a ?class .
}"""
)

#: Parameters ``?class`` and ``?kitchen`` (IRIs).
OBJECTS_BY_KIND_IN_KITCHEN = (
    PREFIX
    + """SELECT ?object ?class ?kitchen WHERE {
  #BINDINGS
  ?object am:inKitchen ?kitchen ; a ?class .
}"""
)

#: Parameter ``?since`` (xsd:dateTime): handles with no succeeded clean episode that ended
#: at or after it. (OPTIONAL, not MINUS: the filter needs the outer binding of ?since.)
HANDLES_NOT_CLEANED_SINCE = (
    PREFIX
    + """SELECT ?handle ?since WHERE {
  #BINDINGS
  ?handle a am:Handle .
  OPTIONAL {
    ?episode am:actedOn ?handle ; am:action am:Clean ; am:outcome am:Succeeded ; am:endTime ?end .
    FILTER (?end >= ?since)
  }
  FILTER (!BOUND(?episode))
}"""
)

#: All object positions (for the in-memory spatial index).
OBJECT_POSITIONS = (
    PREFIX
    + """SELECT ?object ?frame ?x ?y ?z WHERE {
  ?object a am:ArticulatedObject ; am:hasPose ?pose .
  ?pose am:frame ?frame ; am:x ?x ; am:y ?y ; am:z ?z .
}"""
)

#: The named queries by name: (SPARQL text, parameter names).
NAMED_QUERIES: dict[str, tuple[str, tuple[str, ...]]] = {
    "nearest_object": (NEAREST_OBJECT, ("px", "py", "pz", "frame")),
    "handle_of": (HANDLE_OF, ("object",)),
    "current_model": (CURRENT_MODEL, ("object",)),
    "never_opened": (NEVER_OPENED, ()),
    "never_opened_in_kitchen": (NEVER_OPENED_IN_KITCHEN, ("kitchen",)),
    "last_attempt_failed": (LAST_ATTEMPT_FAILED, ()),
    "last_attempt_failed_in_kitchen": (LAST_ATTEMPT_FAILED_IN_KITCHEN, ("kitchen",)),
    "objects_by_kind": (OBJECTS_BY_KIND, ("class",)),
    "objects_by_kind_in_kitchen": (OBJECTS_BY_KIND_IN_KITCHEN, ("class", "kitchen")),
    "handles_not_cleaned_since": (HANDLES_NOT_CLEANED_SINCE, ("since",)),
}
