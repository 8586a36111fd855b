// The task page (/): picture, agents, feasible set, plan, events; Undo and Reset.
'use strict';

(() => {
  const { el, $, fillList, cost, agentTag, post, eventSummary, showAnswer } = Andor;
  const LIMIT = 200;
  let latest = null;
  let zoom = null;   // null: fit to the pane; else a scale of the natural size
  let focused = false;

  function itemKey(kind, graph, name) { return `${kind}:${graph}:${name}`; }
  function readable(scope) { return Andor.scopeParts(scope).join(' › '); }

  function renderAgents(state) {
    const assignments = (state.assignments && state.assignments.assignments) || {};
    const availability = (state.feasible && state.feasible.agents) || {};
    const rows = Object.entries(assignments).map(([agent, arc]) => {
      const away = availability[agent] && availability[agent].available === false;
      return el('li', { dataset: { agent } },
        agentTag(agent, 'human'),
        el('span', { class: 'grow' },
          arc ? el('span', { class: 'name', text: arc.name }) : el('span', { class: 'empty', text: away ? 'not available' : 'nothing to do now' }),
          arc ? el('div', { class: 'scope', text: readable(arc.graph) }) : null,
          away && availability[agent].reason ? el('div', { class: 'scope', text: availability[agent].reason }) : null),
        arc ? el('span', { class: 'cost', text: cost(arc.cost) }) : null,
        el('a', { href: `/agent/${encodeURIComponent(agent)}${location.search}`, text: 'console' }));
    });
    fillList($('agents'), rows, LIMIT, 'no agents yet');
    $('consoles').replaceChildren(...Object.keys(assignments).map((agent) =>
      el('a', { href: `/agent/${encodeURIComponent(agent)}${location.search}`, text: `${agent}'s console` })));
  }

  function renderFeasible(state) {
    const items = (state.feasible && state.feasible.feasible) || [];
    const rows = items.map((item) => el('li', { dataset: { kind: item.kind, graph: item.graph, name: item.name } },
      el('span', { class: 'kind', text: item.kind === 'node' ? 'node' : 'arc' }),
      el('span', { class: 'grow' },
        el('span', { class: 'name', text: item.name }),
        item.kind === 'hyperarc' ? el('span', { class: 'scope', text: ` → ${item.parent}` }) : null,
        el('div', { class: 'scope', text: readable(item.graph) })),
      item.agent ? agentTag(item.agent, 'human') : null,
      el('span', { class: 'cost', text: cost(item.cost) })));
    fillList($('feasible'), rows, LIMIT, state.feasible && state.feasible.solved ? 'nothing: the task is done' : 'nothing');
  }

  function renderBlocked(state) {
    const blocked = (state.feasible && state.feasible.blocked) || [];
    $('blocked-card').hidden = !blocked.length;
    fillList($('blocked'), blocked.map((item) => el('li', {},
      el('span', { class: 'badge state-blocked', text: 'blocked' }),
      el('span', { class: 'grow' }, el('span', { class: 'name', text: item.name }),
        el('div', { class: 'scope', text: `${item.graph}${item.agent ? ` · ${item.agent}` : ''}${item.reason ? ` · ${item.reason}` : ''}` })))), LIMIT);
  }

  function renderPlan(state) {
    const plan = state.plan;
    const steps = (plan && plan.steps) || [];
    const stuck = plan && plan.dead_end;
    $('plan-summary').textContent = !plan ? '' : stuck ? `no plan: the task is stuck (revision ${plan.revision})`
      : `${steps.length} steps left (revision ${plan.revision})`;
    fillList($('plan'), steps.map((step) => el('li', { class: step.feasible ? 'now' : '' },
      el('span', { class: 'kind', text: step.kind === 'node' ? 'node' : 'arc' }),
      el('span', { class: 'grow' }, el('span', { class: 'name', text: step.name }),
        el('div', { class: 'scope', text: readable(step.graph) })),
      step.agent ? agentTag(step.agent, 'human') : null)), 60, !plan ? 'waiting for get_plan' : stuck ? 'none: see the box at the top' : 'nothing left');
  }

  function renderEvents(state) {
    const events = (state.events || []).slice(-60).reverse();
    fillList($('events'), events.map((event) => el('li', { class: event.accepted ? 'accepted' : 'rejected' },
      el('span', { class: 'mark ' + (event.accepted ? 'ok' : 'no'), text: event.accepted ? '✓' : '✗' }),
      el('span', { class: 'grow', text: eventSummary(event) }),
      el('span', { class: 'time', text: event.received_at ? new Date(event.received_at * 1000).toLocaleTimeString() : '' }),
      event.accepted ? null : el('span', { class: 'reason', text: `${event.reason}${event.code ? ` (${event.code})` : ''}` }))),
    LIMIT, 'no reports since the dashboard started');
  }

  /** Mark on the picture what each agent should do next, and what is blocked. */
  function markPicture(state) {
    const picture = $('picture');
    for (const node of picture.querySelectorAll('.next-action, .blocked')) node.classList.remove('next-action', 'blocked');
    const assignments = (state.assignments && state.assignments.assignments) || {};
    for (const arc of Object.values(assignments)) {
      if (!arc) continue;
      const node = document.getElementById(itemKey('hyperarc', arc.graph, arc.name));
      if (node && picture.contains(node)) node.classList.add('next-action');
    }
    for (const item of (state.feasible && state.feasible.blocked) || []) {
      const node = document.getElementById(itemKey('hyperarc', item.graph, item.name));
      if (node && picture.contains(node)) node.classList.add('blocked');
    }
    // Items the structured view shows get the same marks.
    for (const row of picture.querySelectorAll('li[data-key]')) {
      const badge = row.querySelector('.badge');
      if (!badge || !row.dataset.state) continue;
      badge.className = `badge state-${row.dataset.state}`;
      badge.textContent = row.dataset.state === 'open' ? 'not yet' : row.dataset.state;
    }
    for (const item of (state.feasible && state.feasible.blocked) || []) {
      const row = picture.querySelector(`li[data-key="${CSS.escape(itemKey('hyperarc', item.graph, item.name))}"]`);
      if (row) { const badge = row.querySelector('.badge'); badge.className = 'badge state-blocked'; badge.textContent = 'blocked'; }
    }
  }

  function naturalSize(svg) {
    const box = svg.viewBox.baseVal;
    return [box.width * 96 / 72, box.height * 96 / 72];   // Graphviz's points -> CSS pixels
  }

  function applyZoom() {
    const picture = $('picture');
    const svg = picture.querySelector('svg');
    picture.classList.toggle('fit', zoom === null);
    if (!svg) return;
    const [width, height] = naturalSize(svg);
    const scale = zoom !== null ? zoom
      : Math.min(1, (picture.clientWidth - 4) / width, (picture.clientHeight - 10) / height);
    svg.style.width = `${Math.max(40, Math.round(width * scale))}px`;
  }

  function currentScale() {
    const svg = $('picture').querySelector('svg');
    if (!svg) return 1;
    return svg.getBoundingClientRect().width / naturalSize(svg)[0];
  }

  /** Scroll the picture so that `node` is in the middle of the pane. */
  function centre(node) {
    const box = $('picture');
    const pane = box.getBoundingClientRect();
    const rect = node.getBoundingClientRect();
    box.scrollLeft += rect.left - pane.left - (box.clientWidth - rect.width) / 2;
    box.scrollTop += rect.top - pane.top - (box.clientHeight - rect.height) / 2;
  }

  /** The first time a picture too big to read whole is shown: readable size, around the first
   * agent's next action (else the first feasible item). */
  function focusFirstPicture() {
    const svg = $('picture').querySelector('svg');
    if (focused || !svg || !latest) return;
    focused = true;
    if (zoom !== null || currentScale() >= 0.45) return;
    const assignments = (latest.assignments && latest.assignments.assignments) || {};
    const targets = Object.values(assignments).filter(Boolean)
      .map((arc) => itemKey('hyperarc', arc.graph, arc.name))
      .concat(((latest.feasible && latest.feasible.feasible) || []).map((i) => itemKey(i.kind, i.graph, i.name)));
    const node = targets.map((id) => document.getElementById(id)).find((n) => n && svg.contains(n));
    zoom = 0.75;   // Graphviz's own size (points as pixels): 10 px labels
    applyZoom();
    if (node) centre(node);
  }

  function renderSvg(picture) {
    const box = $('picture');
    box.innerHTML = picture.svg;   // made by Graphviz from the planner's DOT (text escaped)
    const svg = box.querySelector('svg');
    svg.removeAttribute('width');
    svg.removeAttribute('height');
    for (const group of svg.querySelectorAll('g[id]')) {
      const title = group.querySelector(':scope > title');
      if (title) title.textContent = group.id.replace(/^(node|hyperarc|graph):/, '$1 ');
    }
    svg.addEventListener('click', (click) => {
      if (zoom !== null) return;
      // From the overview, a click zooms to full size around that point.
      const rect = svg.getBoundingClientRect();
      const fx = (click.clientX - rect.left) / rect.width;
      const fy = (click.clientY - rect.top) / rect.height;
      zoom = 1;
      applyZoom();
      box.scrollLeft = fx * svg.getBoundingClientRect().width - box.clientWidth / 2;
      box.scrollTop = fy * svg.getBoundingClientRect().height - box.clientHeight / 2;
    });
    applyZoom();
  }

  function renderStructured(picture) {
    const byScope = new Map(picture.instances.map((instance) => [instance.scope, instance]));
    const lowerOf = new Map();   // scope of a lower instance -> the instance holding its arc
    for (const instance of picture.instances) {
      for (const item of instance.items) if (item.lower) lowerOf.set(item.lower, instance.scope);
    }
    function section(instance) {
      const counts = {};
      for (const item of instance.items) counts[item.state] = (counts[item.state] || 0) + 1;
      const summary = ['solved', 'feasible', 'consumed'].filter((s) => counts[s]).map((s) => `${counts[s]} ${s}`).join(', ');
      const rows = instance.items.map((item) => {
        const key = itemKey(item.kind, instance.scope, item.name);
        const lower = item.lower && byScope.get(item.lower);
        return el('li', { dataset: { key, state: item.state } },
          el('span', { class: `badge state-${item.state}`, text: item.state === 'open' ? 'not yet' : item.state }),
          el('span', { class: 'kind', text: item.kind === 'node' ? 'node' : 'arc' }),
          el('span', { class: 'grow' },
            el('span', { class: 'name', text: item.name + (item.root ? ' (root)' : '') }),
            item.kind === 'hyperarc' ? el('span', { class: 'scope', text: ` ${item.children.join(' + ')} → ${item.parent}` }) : null,
            lower ? section(lower) : null),
          item.agent ? agentTag(item.agent, 'human') : null,
          item.kind === 'hyperarc' ? el('span', { class: 'cost', text: item.cost === null ? 'no solution' : `cost ${item.cost}` }) : null);
      });
      const details = el('details', { class: 'instance ' + (instance.active ? 'active' : 'inactive'), open: instance.active, dataset: { scope: instance.scope } },
        el('summary', {}, instance.scope, el('span', { class: 'note', text: `${instance.active ? 'active' : 'inactive'}${summary ? ' · ' + summary : ''}` })),
        el('ul', { class: 'rows' }, rows));
      return details;
    }
    const tops = picture.instances.filter((instance) => !lowerOf.has(instance.scope));
    $('picture').replaceChildren(...tops.map(section));
  }

  function renderPicture(picture) {
    const box = $('picture');
    const keep = [box.scrollLeft, box.scrollTop];
    $('picture-note').textContent = picture.note;
    box.dataset.layout = picture.layout;
    for (const id of ['zoom-in', 'zoom-out', 'zoom-fit']) $(id).hidden = picture.layout !== 'graphviz';
    if (picture.layout === 'graphviz') renderSvg(picture);
    else renderStructured(picture);
    [box.scrollLeft, box.scrollTop] = keep;
    if (latest) markPicture(latest);
    if (picture.layout === 'graphviz') focusFirstPicture();
  }

  function renderState(state) {
    latest = state;
    $('planner-name').textContent = state.planner;
    if (state.feasible) $('revision').textContent = state.feasible.revision;
    Andor.showStatus(state);
    Andor.showProgress(state);
    renderAgents(state);
    renderFeasible(state);
    renderBlocked(state);
    renderPlan(state);
    renderEvents(state);
    markPicture(state);
    focusFirstPicture();
    if (state.feasible) Andor.markApplied(state.feasible.revision);
  }

  async function change(path, question) {
    if (question && !window.confirm(question)) return;
    showAnswer($('answer'), await post(path, {}));
  }

  $('undo').addEventListener('click', () => change('/api/undo'));
  $('reset').addEventListener('click', () => change('/api/reset', 'Start the whole task over? Every report so far is dropped.'));
  $('zoom-fit').addEventListener('click', () => { zoom = null; applyZoom(); });
  $('zoom-in').addEventListener('click', () => { zoom = Math.min(4, (zoom ?? currentScale()) * 1.5); applyZoom(); });
  $('zoom-out').addEventListener('click', () => { zoom = Math.max(0.05, (zoom ?? currentScale()) / 1.5); applyZoom(); });
  window.addEventListener('resize', () => { if (zoom === null) applyZoom(); });
  Andor.connect({ state: renderState, picture: renderPicture });
})();
