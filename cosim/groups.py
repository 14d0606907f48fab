"""Strongly coupled groups (``[groups.NAME]``): model-exchange components as one system.

A group's components are integrated by one CVode over all their states
(:meth:`cosim.model_exchange.ModelExchangeStepper.group`); their connections to each other,
the group's *links*, are passed wherever the integrator evaluates the group, so there is no
communication step, no delay and no hold between them. To the rest of the system the group
is one component: it is stepped once per communication point, at the position of its first
component in the stepping order, and the order is derived from the connections with the
group contracted to one node.

A link's source output is read after the links that set the inputs it depends on (the
output dependencies of ``<ModelStructure>``; a continuous state depends on no input, an
output without declared dependencies on every input). A cycle of such dependencies is an
algebraic loop: one link of each cycle is *torn*, its target's value the unknown of a Newton
iteration that the group's integrator solves wherever it passes the links
(:meth:`cosim.model_exchange.ModelExchangeStepper.pass_links`). A loop through a discrete
value has no Newton iteration and is refused, naming the loop.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from cosim.errors import CosimValueError
from cosim.model_exchange import Link
from cosim.system import ConnectionConfig, GroupConfig, SystemConfig


def members_in_order(system: SystemConfig, group: GroupConfig) -> list[str]:
    """The group's components in the order of the system's components: the order of the
    group's stepper (its member indices, which its links name) and of the stepping order,
    whatever order ``[groups.NAME] components`` lists them in."""
    return [c.name for c in system.components if c.name in group.components]


def internal_connections(system: SystemConfig, group: GroupConfig) -> list[ConnectionConfig]:
    """The connections from a component of ``group`` to a component of it."""
    members = set(group.components)
    return [c for c in system.connections
            if c.source_component in members and c.target_component in members]


def contracted_order(system: SystemConfig, order_of: Any
                     ) -> tuple[list[str], list[tuple[str, str]]]:
    """The stepping order with each group as one node, its components kept together in file
    order at the group's position.

    Parameters
    ----------
    system : SystemConfig
    order_of : callable
        ``order_of(names, edges) -> (order, broken edges)``, the master's Gauss-Seidel order.

    Returns
    -------
    order : list of str
        Component names.
    broken : list of (source, target)
        Component-level edges along which the consumer is stepped before the producer.
    """
    node = {c.name: c.name for c in system.components}
    for g in system.groups:
        for m in g.components:
            node[m] = f"group {g.name}"
    names = list(dict.fromkeys(node[c.name] for c in system.components))
    edges = [(node[c.source_component], node[c.target_component]) for c in system.connections
             if node[c.source_component] != node[c.target_component]]
    order, broken_nodes = order_of(names, edges)
    members = {f"group {g.name}": members_in_order(system, g) for g in system.groups}
    expanded = [name for n in order for name in members.get(n, [n])]
    broken = sorted({(c.source_component, c.target_component) for c in system.connections
                     if (node[c.source_component], node[c.target_component]) in broken_nodes},
                    key=lambda e: (expanded.index(e[1]), expanded.index(e[0])))
    # a connection from a component to itself outside any group is always "broken"
    broken.extend((c.source_component, c.target_component) for c in system.connections
                  if c.source_component == c.target_component
                  and system.group_of(c.source_component) is None
                  and (c.source_component, c.target_component) not in broken)
    return expanded, broken


def group_links(system: SystemConfig, group: GroupConfig, infos: Mapping[str, Any],
                unit_conversions: Mapping[str, tuple[float, float]],
                transformed: Sequence[str] = ()) -> tuple[Link, ...]:
    """The group's links in an order that passes each source output after the links that
    set the inputs it depends on.

    Parameters
    ----------
    system : SystemConfig
    group : GroupConfig
    infos : mapping of component name to :class:`cosim.master.FmuInfo`
    unit_conversions : mapping ``"a.x->b.y"`` -> (factor, offset)
        The plan's unit conversions (applied on the link).
    transformed : sequence of str
        Connection keys (``"a.x"`` or ``"a.x->b.y"``) that carry fault or other transforms.

    Raises
    ------
    CosimValueError
        A link carries a fault (the master's transforms act at communication points, not
        inside the integrator), or the links form an algebraic loop.
    """
    members = members_in_order(system, group)
    connections = internal_connections(system, group)
    for c in connections:
        if c.source in transformed or f"{c.source}->{c.target}" in transformed:
            raise CosimValueError(
                f"groups.{group.name}: connection {c.source} -> {c.target} inside the group "
                f"carries a fault or transform, which the master applies at communication "
                f"points only; a group passes its connections inside the integrator")
    fed_by = {c.target: c for c in connections}  # input "comp.var" -> the link feeding it

    def depends_on(c: ConnectionConfig) -> list[ConnectionConfig]:
        """The links that must be passed before ``c``'s source output is read."""
        comp, var = c.source_component, c.source_variable
        me = infos[comp].model_exchange
        inputs = me.inputs_of(var) if me is not None else None
        if inputs is None:  # undeclared: every input of the component
            inputs = [v.name for v in infos[comp].variables.values() if v.causality == "input"]
        return [fed_by[f"{comp}.{i}"] for i in inputs if f"{comp}.{i}" in fed_by]

    def continuous(c: ConnectionConfig) -> bool:
        src = infos[c.source_component].variables[c.source_variable]
        dst = infos[c.target_component].variables[c.target_variable]
        return (src.type == "Real" and src.variability == "continuous"
                and dst.variability == "continuous")

    def loop_through(c: ConnectionConfig) -> list[ConnectionConfig] | None:
        """A loop from ``c`` back to it, each link's source depending on the input the
        link before it sets, or None."""
        paths, seen = [[c]], {id(c)}
        while paths:  # breadth first, along the dependencies (against the flow)
            path = paths.pop(0)
            for d in depends_on(path[-1]):
                if d is c:
                    return [c, *reversed(path)]
                if id(d) not in seen:
                    seen.add(id(d))
                    paths.append(path + [d])
        return None

    # every discrete link on a loop, not only those on the loops the search below meets
    # first: a loop can also close through a link torn on another loop
    for c in connections:
        loop = None if continuous(c) else loop_through(c)
        if loop is not None:
            text = " then ".join(f"{x.source}->{x.target}" for x in loop)
            raise CosimValueError(
                f"groups.{group.name}: algebraic loop (each output depends on the input "
                f"the previous connection sets): {text}; it passes discrete values "
                f"({c.source}->{c.target}), which no Newton iteration "
                f"solves: break it with an output that does not depend on its inputs, or "
                f"leave one component out of the group")

    ordered: list[ConnectionConfig] = []
    tears: set[int] = set()
    state: dict[int, str] = {}  # id -> "visiting" | "done"

    def visit(c: ConnectionConfig) -> None:
        if state.get(id(c)) == "done" or id(c) in tears:
            return
        if state.get(id(c)) == "visiting":  # an algebraic loop through c: c is torn
            tears.add(id(c))
            return
        state[id(c)] = "visiting"
        for before in depends_on(c):
            visit(before)
        state[id(c)] = "done"
        ordered.append(c)

    for c in connections:
        visit(c)
    links = []
    for c in ordered:
        src = infos[c.source_component].variables[c.source_variable]
        dst = infos[c.target_component].variables[c.target_variable]
        factor, offset = unit_conversions.get(f"{c.source}->{c.target}", (1.0, 0.0))
        links.append(Link(members.index(c.source_component), src.value_reference,
                          members.index(c.target_component), dst.value_reference, src.type,
                          continuous(c), factor, offset, tear=id(c) in tears,
                          name=f"{c.source} -> {c.target}"))
    return tuple(links)


def check_groups(system: SystemConfig, interface_of: Any, infos: Mapping[str, Any]) -> None:
    """Refuse a group whose components are not all run as model exchange (FMI 2.0 or 3.0).

    ``interface_of(component, info) -> str``: the interface the master runs a component
    with.
    """
    for g in system.groups:
        for m in g.components:
            info = infos[m]
            if interface_of(system.component(m), info) != "model-exchange":
                raise CosimValueError(
                    f"groups.{g.name}.components: {m!r} is run as co-simulation (its FMU has "
                    f"that interface; give interface = \"model-exchange\" if it has both); a "
                    f"group integrates model-exchange components")
