"""Generators of graph files: the table-assembly family of the T-RO paper.

Leg i is connected to what was built so far (the plate for leg 1, ``Leg<i-1>_Plate_connected``
after that) from ``Leg<i>_T`` in four ways: the robot directly (cost 1); the robot moves the leg
to ``Leg<i>_middlePose`` (cost 2) and then the robot (1) or the human (2) connects it; or the
human directly (5). Flat: 3N+3 nodes, 5N+2 arcs, 4^N solution trees. Hierarchical: one arc per
leg, refined by one lower graph that holds the four ways.
"""
from __future__ import annotations

import os

LOWER_FILE = 'basic_connection.txt'


def _arc(name: str, parent: str, cost: int, children: list[str], lower: str = '-') -> str:
    return '\n'.join([f'{name} {len(children)} {parent} {cost} {lower}', *children])


def _table(legs: int, leg_nodes: list[str], leg_arcs, final_arc: str) -> str:
    """The parts both tables share: the plate, the legs one after the other, the final arc.

    ``leg_arcs(i, base)`` gives the arcs that connect leg i to ``base``, what was built so
    far (the plate for leg 1, ``Leg<i-1>_Plate_connected`` after that).
    """
    if legs < 1:
        raise ValueError('a table needs at least one leg')
    nodes = ['Plate_initPose', 'Plate_assemblyPose']
    nodes += [f'Leg{i}_{what}' for what in leg_nodes for i in range(1, legs + 1)]
    nodes.append('Table_FinalPose')
    lines = [f'TableAssembly {len(nodes)} Table_FinalPose']
    lines += [f'{n} 0' for n in nodes]
    lines.append(_arc('h0', 'Plate_assemblyPose', 1, ['Plate_initPose']))
    for i in range(1, legs + 1):
        base = 'Plate_assemblyPose' if i == 1 else f'Leg{i - 1}_Plate_connected'
        lines.extend(leg_arcs(i, base))
    lines.append(_arc(final_arc, 'Table_FinalPose', 1, [f'Leg{legs}_Plate_connected']))
    return '\n'.join(lines) + '\n'


def flat_table(legs: int) -> str:
    """The flat N-leg table (file names and node names as in the reference's data)."""
    def four_ways(i: int, base: str) -> list[str]:
        leg, middle, done = f'Leg{i}_T', f'Leg{i}_middlePose', f'Leg{i}_Plate_connected'
        k = 5 * (i - 1)
        return [_arc(f'h{k + 1}', middle, 2, [leg, base]),
                _arc(f'h{k + 2}', done, 1, [leg, base]),
                _arc(f'h{k + 3}', done, 1, [middle]),
                _arc(f'h{k + 4}_human', done, 2, [middle]),
                _arc(f'h{k + 5}_human', done, 5, [leg, base])]

    return _table(legs, ['T', 'middlePose', 'Plate_connected'], four_ways,
                  f'h{max(31, 5 * legs + 1)}')


def connection_graph() -> str:
    """The lower graph of the hierarchical table: the four ways to connect one leg."""
    lines = ['ConnectLegPlate 4 Leg_Plate_Connected',
             'Leg_Plate_Connected 0', 'Leg_T 0', 'Leg_middlePose 0', 'Plate 0',
             _arc('h1', 'Leg_middlePose', 2, ['Leg_T', 'Plate']),
             _arc('h2', 'Leg_Plate_Connected', 1, ['Leg_T', 'Plate']),
             _arc('h3', 'Leg_Plate_Connected', 1, ['Leg_middlePose']),
             _arc('h4_human', 'Leg_Plate_Connected', 2, ['Leg_middlePose']),
             _arc('h5_human', 'Leg_Plate_Connected', 5, ['Leg_T', 'Plate'])]
    return '\n'.join(lines) + '\n'


def hierarchical_table(legs: int) -> str:
    """The top graph of the hierarchical N-leg table (refined by `connection_graph`)."""
    def refined(i: int, base: str) -> list[str]:
        return [_arc(f'h{i}', f'Leg{i}_Plate_connected', 1, [f'Leg{i}_T', base],
                     'basic_connection')]

    return _table(legs, ['T', 'Plate_connected'], refined, f'h{max(21, legs + 1)}')


def write_table(directory: str, legs: int, hierarchical: bool = False) -> str:
    """Write a table graph (and its lower graph) into directory; return the top file."""
    os.makedirs(directory, exist_ok=True)
    if hierarchical:
        top = os.path.join(directory, 'TableAssembly_hierarchical.txt')
        with open(os.path.join(directory, LOWER_FILE), 'w', encoding='utf-8') as stream:
            stream.write(connection_graph())
        text = hierarchical_table(legs)
    else:
        top = os.path.join(directory, 'TableAssembly.txt')
        text = flat_table(legs)
    with open(top, 'w', encoding='utf-8') as stream:
        stream.write(text)
    return top
