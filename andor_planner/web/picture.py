"""The picture of the task: Graphviz's layout of the planner's DOT, or a structured view.

`draw` turns the text of ``~/graph_dot`` into what the page shows: an SVG laid out by
Graphviz's ``dot`` when it is installed (and the graph is not too big for a picture), else
the instances and items `read_dot` finds in the text, which the page shows as nested
sections with state badges. Either way the result says which it is and why.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass
import functools
import shutil
import subprocess
from typing import Optional

from ..core.dot import DrawnInstance, fold_inactive, read_dot

LAYOUTS = ('auto', 'graphviz', 'structured')
FOLDS = ('auto', 'always', 'never')
#: fold_inactive:=auto folds the inactive lower graphs of hierarchies bigger than this.
FOLD_ABOVE_INSTANCES = 12
#: A layout that takes longer than this is abandoned for the structured view.
DOT_TIMEOUT = 60.0


@dataclass(frozen=True, slots=True)
class Picture:
    """What the page draws: ``layout`` is 'graphviz' (``svg`` set) or 'structured'
    (``instances`` set); ``note`` says which and why, in a sentence."""

    layout: str
    note: str
    items: int
    svg: Optional[str] = None
    instances: Optional[list[dict]] = None

    def as_json(self) -> dict:
        return asdict(self)


@functools.lru_cache(maxsize=1)
def graphviz_version() -> Optional[str]:
    """Graphviz's version (``2.43.0``) when its ``dot`` is on PATH, else None."""
    dot = shutil.which('dot')
    if dot is None:
        return None
    try:
        out = subprocess.run([dot, '-V'], capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return None
    words = out.stderr.split()
    # "dot - graphviz version 2.43.0 (0)"
    return words[words.index('version') + 1] if 'version' in words[:-1] else 'unknown'


def render_svg(dot_text: str, timeout: float = DOT_TIMEOUT) -> str:
    """``dot -Tsvg`` of the text: the <svg> element alone (no XML prolog, no doctype), ready
    to be put into a page. Raises OSError or subprocess.SubprocessError when Graphviz fails."""
    out = subprocess.run(['dot', '-Tsvg'], input=dot_text.encode('utf-8'),
                         capture_output=True, timeout=timeout, check=True)
    svg = out.stdout.decode('utf-8', errors='replace')
    return svg[svg.find('<svg'):]


def _structured(instances: list[DrawnInstance]) -> list[dict]:
    return [asdict(instance) for instance in instances]


def draw(dot_text: str, layout: str = 'auto', max_items: int = 3000,
         fold: str = 'auto') -> Picture:
    """The picture of one ``~/graph_dot`` text, laid out as `layout` asks where it can be;
    `fold` says whether a Graphviz picture leaves out the inactive lower graphs ('auto':
    in hierarchies of more than FOLD_ABOVE_INSTANCES instances)."""
    if layout not in LAYOUTS:
        raise ValueError(f'layout must be one of {", ".join(LAYOUTS)}, not {layout!r}')
    if fold not in FOLDS:
        raise ValueError(f'fold must be one of {", ".join(FOLDS)}, not {fold!r}')
    try:
        instances = read_dot(dot_text)
    except ValueError as err:
        return Picture('structured', f'the planner\'s graph_dot could not be read: {err}', 0,
                       instances=[])
    items = sum(len(instance.items) for instance in instances)
    version = graphviz_version()
    drawn, folded = dot_text, 0
    if fold == 'always' or (fold == 'auto' and len(instances) > FOLD_ABOVE_INSTANCES):
        drawn, folded = fold_inactive(dot_text)
    drawn_items = items - sum(len(i.items) for i in instances if not i.active) if folded \
        else items
    if layout == 'structured':
        note = 'structured view (the dashboard runs with layout:=structured)'
    elif version is None:
        note = ('structured view: Graphviz is not installed where the dashboard runs '
                '(apt-get install graphviz gives the picture)')
    elif drawn_items > max_items:
        note = (f'structured view: {drawn_items} items is more than max_picture_items '
                f'({max_items}) for a picture')
    else:
        try:
            svg = render_svg(drawn)
        except (OSError, subprocess.SubprocessError) as err:
            detail = getattr(err, 'stderr', b'') or b''
            note = (f'structured view: Graphviz failed ({type(err).__name__}'
                    f'{": " + detail.decode(errors="replace").strip() if detail else ""})')
        else:
            note = f'laid out by Graphviz dot {version}'
            if folded:
                note += (f'; {folded} inactive lower graph{"s" if folded > 1 else ""} left out '
                         '(fold_inactive:=never draws them)')
            return Picture('graphviz', note, items, svg=svg)
    return Picture('structured', note, items, instances=_structured(instances))
