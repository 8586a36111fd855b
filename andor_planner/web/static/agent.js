// An agent's console (/agent/<name>): the next action in large type, Done, Can't do it, Undo.
'use strict';

(() => {
  const { el, $, fillList, cost, agentTag, scopeParts, post, showAnswer } = Andor;
  const agent = decodeURIComponent(location.pathname.replace(/^\/agent\//, '').replace(/\/$/, ''));
  let latest = null;
  let action = null;   // {graph, name, cost} the planner gives this agent now
  let busy = false;

  document.title = `${agent}: andor_planner console`;
  $('agent-name').textContent = agent;
  $('task-link').href = `/${location.search}`;

  function sameArc(a, b) { return a && b && a.graph === b.graph && a.name === b.name; }

  function where(graph) {
    const crumbs = [];
    for (const part of scopeParts(graph)) {
      if (crumbs.length) crumbs.push(el('span', { class: 'sep', text: ' › ' }));
      crumbs.push(el('span', { class: 'crumb', text: part }));
    }
    return crumbs;
  }

  function report(arc, kind, reason) {
    const body = { kind, name: arc.name, graph: arc.graph, agent };
    if (reason) body.reason = reason;
    return send('/api/report', body);
  }

  async function send(path, body) {
    busy = true;
    updateButtons();
    const result = await post(path, body);
    busy = false;
    showAnswer($('answer'), result);
    updateButtons();
    return result;
  }

  function updateButtons() {
    const connected = latest && latest.connected;
    $('done').disabled = busy || !connected || !action;
    $('cant').disabled = busy || !connected || !action || !(latest && latest.failures_supported);
    $('cant-hint').hidden = !latest || !latest.connected || latest.failures_supported || !action;
    $('undo').disabled = busy || !connected;
    // Nothing to do: no buttons to press (they come back with the next action).
    $('action-buttons').hidden = !action;
  }

  function renderAction(state) {
    const feasible = state.feasible || {};
    const assignments = (state.assignments && state.assignments.assignments) || null;
    const known = !assignments || agent in assignments;
    const next = assignments && known ? assignments[agent] : null;
    if (!sameArc(next, action)) $('cant-form').hidden = true;
    action = next;
    const name = $('action-name');
    if (!known) {
      name.className = 'action-name idle';
      name.textContent = `No agent "${agent}" in this task`;
      $('action-where').replaceChildren(`Agents: ${Object.keys(assignments).join(', ')}`);
      $('action-detail').textContent = '';
    } else if (action) {
      const item = (feasible.feasible || []).find((i) => i.kind === 'hyperarc' && sameArc(i, action));
      const steps = (state.plan && state.plan.steps) || [];
      const index = steps.findIndex((s) => s.kind === 'hyperarc' && sameArc(s, action));
      name.className = 'action-name';
      name.textContent = action.name;
      $('action-where').replaceChildren(...where(action.graph));
      const parts = [];
      if (item) parts.push(`makes ${item.parent} from ${item.children.join(' + ')}`);
      parts.push(cost(action.cost));
      if (index >= 0) parts.push(`step ${index + 1} of the ${steps.length} left in the plan`);
      $('action-detail').textContent = parts.join(' · ');
    } else {
      name.className = 'action-name idle';
      const availability = (feasible.agents || {})[agent];
      const stuck = feasible.dead_end && feasible.stuck;
      const awaited = stuck && stuck.kind === 'waiting_for_agent' ? stuck.agent : null;
      name.textContent = feasible.solved ? 'The task is done' :
        awaited === agent ? 'The task is waiting for you' :
          availability && availability.available === false ? 'You are marked not available' :
            awaited ? `Waiting for the ${awaited}` :
              feasible.dead_end ? 'The task is at a dead end' : 'Nothing for you right now';
      $('action-where').replaceChildren(feasible.solved ? '' :
        awaited === agent ? 'You are marked away; when you are back, the task goes on.' :
          feasible.dead_end ? 'The box above says why, and what can be done.' :
            'The plan has no step for you at the moment; this page changes when it has.');
      $('action-detail').textContent = '';
    }
  }

  function renderAlternatives(state) {
    const items = ((state.feasible && state.feasible.feasible) || [])
      .filter((i) => i.kind === 'hyperarc' && i.agent === agent && !sameArc(i, action));
    $('alternatives-card').hidden = !items.length;
    fillList($('alternatives'), items.map((item) => el('li', {},
      el('span', { class: 'grow' }, el('span', { class: 'name', text: item.name }),
        el('div', { class: 'scope', text: `${scopeParts(item.graph).join(' › ')} · makes ${item.parent}` })),
      el('span', { class: 'cost', text: cost(item.cost) }),
      el('button', { type: 'button', class: 'did-instead', text: 'I did this', onclick: () => report(item, 'hyperarc') }))), 50);
  }

  function renderBlocked(state) {
    const blocked = ((state.feasible && state.feasible.blocked) || []).filter((b) => !b.agent || b.agent === agent);
    $('blocked-card').hidden = !blocked.length;
    fillList($('blocked'), blocked.map((b) => el('li', {},
      el('span', { class: 'badge state-blocked', text: 'blocked' }),
      el('span', { class: 'grow' }, el('span', { class: 'name', text: b.name }),
        el('div', { class: 'scope', text: `${b.graph}${b.reason ? ` · ${b.reason}` : ''}` })))), 50);
  }

  function renderOthers(state) {
    const assignments = (state.assignments && state.assignments.assignments) || {};
    const rows = Object.entries(assignments).filter(([other]) => other !== agent).map(([other, arc]) =>
      el('li', {}, agentTag(other, 'human'),
        el('span', { class: 'grow' }, arc ? el('span', { class: 'name', text: arc.name }) : el('span', { class: 'empty', text: 'nothing to do now' }),
          arc ? el('div', { class: 'scope', text: scopeParts(arc.graph).join(' › ') }) : null)));
    fillList($('others'), rows, 20, 'no other agents');
  }

  function renderState(state) {
    latest = state;
    Andor.showStatus(state);
    Andor.showProgress(state);
    renderAction(state);
    renderAlternatives(state);
    renderBlocked(state);
    renderOthers(state);
    updateButtons();
    if (state.feasible) Andor.markApplied(state.feasible.revision);
  }

  $('done').addEventListener('click', () => { if (action) report(action, 'hyperarc'); });
  $('cant').addEventListener('click', () => { $('cant-form').hidden = false; $('cant-reason').focus(); });
  $('cant-cancel').addEventListener('click', () => { $('cant-form').hidden = true; });
  $('cant-form').addEventListener('submit', async (submit) => {
    submit.preventDefault();
    if (!action) return;
    const result = await report(action, 'failed', $('cant-reason').value.trim());
    if (result.status === 200) { $('cant-form').hidden = true; $('cant-reason').value = ''; }
  });
  $('undo').addEventListener('click', () => send('/api/undo', {}));
  Andor.connect({ state: renderState });
})();
