// What both pages share: the live connection, the API calls, small DOM helpers.
// The server pushes {"type": "state"} and {"type": "picture"} messages on /ws.
'use strict';

const Andor = (() => {
  const query = new URLSearchParams(location.search);
  if (query.get('token')) sessionStorage.setItem('andor-token', query.get('token'));
  const token = query.get('token') || sessionStorage.getItem('andor-token') || '';
  // For tests and for whoever wants to know: when each revision reached the page.
  const applied = [];
  window.andorDashboard = { applied };

  /** An element with properties (class, text, title, dataset, on<event>) and children. */
  function el(tag, props, ...children) {
    const node = document.createElement(tag);
    for (const [key, value] of Object.entries(props || {})) {
      if (value === undefined || value === null || value === false) continue;
      if (key === 'class') node.className = value;
      else if (key === 'text') node.textContent = value;
      else if (key === 'dataset') Object.assign(node.dataset, value);
      else if (key.startsWith('on')) node.addEventListener(key.slice(2), value);
      else node.setAttribute(key, value === true ? '' : value);
    }
    for (const child of children.flat()) {
      if (child === null || child === undefined || child === false) continue;
      node.append(child instanceof Node ? child : document.createTextNode(String(child)));
    }
    return node;
  }

  function $(id) { return document.getElementById(id); }

  /** Replace a list's rows; beyond `limit` rows one line says how many more there are. */
  function fillList(list, rows, limit, empty) {
    const shown = rows.slice(0, limit);
    if (rows.length > limit) {
      shown.push(el('li', { class: 'more', text: `… and ${rows.length - limit} more` }));
    }
    if (!rows.length && empty) shown.push(el('li', { class: 'empty', text: empty }));
    list.replaceChildren(...shown);
  }

  function cost(value) {
    return value === null || value === undefined ? 'no solution' : `cost ${value}`;
  }

  function agentTag(agent, human) {
    return el('span', { class: 'agent-tag' + (agent === human ? ' human' : ''), text: agent });
  }

  /** The parts of a scope a person reads: the top graph, then each lower graph with the
   * arc it refines (`TableAssembly:h1:ConnectLegPlate` -> TableAssembly, ConnectLegPlate
   * (for h1)). */
  function scopeParts(scope) {
    const fields = (scope || '').split(':');
    const parts = [fields[0]];
    for (let i = 1; i + 1 < fields.length; i += 2) parts.push(`${fields[i + 1]} (for ${fields[i]})`);
    return parts;
  }

  async function post(path, body) {
    const headers = { 'Content-Type': 'application/json' };
    if (token) headers.Authorization = `Bearer ${token}`;
    let response;
    try {
      response = await fetch(path, { method: 'POST', headers, body: JSON.stringify(body || {}) });
    } catch (err) {
      return { status: 0, doc: { error: `the dashboard does not answer (${err.message})` } };
    }
    let doc;
    try { doc = await response.json(); } catch (err) { doc = { error: response.statusText }; }
    return { status: response.status, doc };
  }

  /** The text of a planner event: what it was about, and whether it was accepted. */
  function eventSummary(event) {
    const what = event.action || event.source || 'event';
    const item = event.name ? ` ${event.name}` : '';
    const scope = event.graph ? ` in ${event.graph}` : '';
    const agent = event.agent ? ` by ${event.agent}` : '';
    return `${what}${item}${scope}${agent}`;
  }

  /** Show the answer to a POST in `box`: accepted, or the planner's reason. */
  function showAnswer(box, result) {
    box.hidden = false;
    const event = result.doc && result.doc.event;
    if (event) {
      box.className = 'answer ' + (event.accepted ? 'accepted' : 'rejected');
      box.textContent = event.accepted
        ? `✓ Accepted: ${eventSummary(event)}`
        : `✗ Not accepted: ${event.reason}${event.code ? ` (${event.code})` : ''}`;
    } else {
      box.className = 'answer rejected';
      box.textContent = `✗ ${result.doc && result.doc.error ? result.doc.error : `HTTP ${result.status}`}`;
    }
  }

  /** Mark the revision the page now shows (after the DOM changed, and once painted). */
  function markApplied(revision) {
    if (revision === undefined || revision === null) return;
    if (document.body.dataset.revision === String(revision)) return;
    document.body.dataset.revision = String(revision);
    const entry = { revision, at: performance.timeOrigin + performance.now(), painted: null };
    applied.push(entry);
    if (applied.length > 5000) applied.splice(0, applied.length - 5000);
    requestAnimationFrame(() => { entry.painted = performance.timeOrigin + performance.now(); });
  }

  /** The page's status chip and banner from a state message. */
  function showStatus(state) {
    const chip = $('status');
    const feasible = state.feasible;
    const banner = $('banner');
    banner.hidden = true;
    banner.className = 'banner';
    if (!state.connected) {
      chip.className = 'chip chip-wait';
      chip.textContent = feasible ? 'planner gone' : 'no planner';
      banner.hidden = false;
      banner.textContent = feasible
        ? `The planner ${state.planner} is not reachable any more; this is its last state.`
        : `Waiting for the planner ${state.planner} (is it running, on this ROS domain?).`;
    } else if (feasible && feasible.dead_end) {
      const waiting = isWaiting(feasible);
      chip.className = waiting ? 'chip chip-waiting' : 'chip chip-dead';
      chip.textContent = waiting ? 'WAITING' : 'DEAD END';
      banner.hidden = false;
      banner.className = waiting ? 'banner stuck waiting' : 'banner stuck dead';
      // Rebuilt with every state: a chain someone opened stays open.
      const open = Boolean(banner.querySelector('details[open]'));
      banner.replaceChildren(...stuckParts(feasible));
      const details = banner.querySelector('details');
      if (details) details.open = open;
    } else if (feasible && feasible.solved) {
      chip.className = 'chip chip-solved';
      chip.textContent = 'SOLVED';
      banner.hidden = false;
      banner.className = 'banner good';
      banner.textContent = 'The task is done.';
    } else {
      chip.className = 'chip chip-run';
      chip.textContent = 'running';
    }
    if (feasible) $('graph-name').textContent = feasible.graph;
  }

  /** Stuck only for want of an agent who is away (~/feasible's stuck.kind). */
  function isWaiting(feasible) {
    return Boolean(feasible.stuck && feasible.stuck.kind === 'waiting_for_agent');
  }

  /** The banner of a stuck run: what it is, the headline, what can be done, and the whole
   * chain behind a disclosure. A planner without a `stuck` object: its one-line reason. */
  function stuckParts(feasible) {
    const stuck = feasible.stuck;
    if (!stuck) {
      return [el('strong', { text: 'Dead end: the task can no longer be finished.' }), ' ',
        el('span', { class: 'stuck-reason', text: feasible.dead_end_reason || '' })];
    }
    const waiting = stuck.kind === 'waiting_for_agent';
    const title = waiting
      ? `${stuck.waiting[0].toUpperCase()}${stuck.waiting.slice(1)}.`
      : 'Dead end: the task cannot be finished as things stand.';
    const remedies = (stuck.remedies || []).map((r) => el('li', { dataset: { action: r.action }, text: r.text }));
    return [
      el('div', { class: 'stuck-title', id: 'stuck-title', text: title }),
      el('p', { class: 'stuck-headline', id: 'stuck-headline', text: stuck.headline }),
      remedies.length ? el('div', { class: 'stuck-remedies' },
        el('span', { class: 'stuck-label', text: 'What can be done:' }),
        el('ul', { id: 'stuck-remedies' }, remedies.map((li, i) => {
          if (i > 0) li.prepend(el('span', { class: 'or', text: 'or ' }));
          return li;
        }))) : null,
      el('details', { class: 'stuck-details', id: 'stuck-details' },
        el('summary', { text: 'details: the whole chain' }),
        el('ol', { class: 'stuck-chain' }, (stuck.chain || []).map((line) => el('li', { text: line }))),
        el('div', { class: 'stuck-raw' }, 'In the planner\'s words: ',
          el('code', { id: 'stuck-reason', text: feasible.dead_end_reason || '' }))),
    ];
  }

  function showProgress(state) {
    const feasible = state.feasible;
    if (!feasible) return;
    const p = feasible.progress || {};
    const total = (p.done || 0) + (p.remaining || 0);
    const bar = $('progress-bar');
    const track = bar.parentElement;
    const stuck = feasible.dead_end || p.fraction === null;
    // Stuck: no completion is claimed (the planner says fraction null); the track shows
    // the stuck look instead of a fill.
    track.className = stuck ? `progress ${isWaiting(feasible) ? 'waiting' : 'dead'}` : 'progress';
    bar.style.width = stuck ? '0%' : `${Math.round(100 * (p.fraction || 0))}%`;
    const human = feasible.human_needed ? ' · the human is needed' : '';
    if (stuck) {
      const word = isWaiting(feasible) ? feasible.stuck.waiting : 'stuck: the task cannot be finished as things stand';
      $('progress-text').textContent = `${p.done} steps done · ${word}`;
    } else {
      $('progress-text').textContent =
        `${p.done} of ${total} steps done · remaining cost ${feasible.remaining_cost ?? '–'}${human}`;
    }
  }

  /** Keep a WebSocket to /ws open (reconnecting), and hand each message to `handlers`. */
  function connect(handlers) {
    let delay = 250;
    const live = $('live');
    function open() {
      const scheme = location.protocol === 'https:' ? 'wss' : 'ws';
      const ws = new WebSocket(`${scheme}://${location.host}/ws`);
      ws.onopen = () => { delay = 250; live.textContent = 'live'; live.className = 'live on'; };
      ws.onmessage = (message) => {
        const data = JSON.parse(message.data);
        if (data.type === 'state') handlers.state(data.state);
        else if (data.type === 'picture' && handlers.picture) handlers.picture(data.picture);
      };
      ws.onclose = () => {
        live.textContent = 'reconnecting…';
        live.className = 'live off';
        setTimeout(open, delay);
        delay = Math.min(delay * 2, 4000);
      };
    }
    open();
  }

  return {
    el, $, fillList, cost, agentTag, scopeParts, post, eventSummary, showAnswer,
    markApplied, showStatus, showProgress, connect, token, isWaiting,
  };
})();
