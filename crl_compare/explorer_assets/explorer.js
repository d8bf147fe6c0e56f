// The explorer's script. It only displays: every exact number (ratios, greedy actions, reach probabilities) was
// computed in Python (crl_compare/explorer.py) and embedded in the page as the JSON block #crl-data.
(function () {
  "use strict";
  const D = JSON.parse(document.getElementById("crl-data").textContent);

  // Big tables travel as base64 of little-endian C-order arrays (S, A, G): index (s, a, goal g) is
  // (s * A + a) * G + col[g], where the G goal columns are every state (a dense run: col[g] = g) or the sampled goals
  // D.goals (a run on sampled goals: col[g] = -1 for a state that is not one).
  function decode(text, Type) {
    const bin = atob(text);
    const bytes = new Uint8Array(bin.length);
    for (let i = 0; i < bin.length; i++) bytes[i] = bin.charCodeAt(i);
    return new Type(bytes.buffer);
  }
  const S = D.n_states, A = D.n_actions, H = D.height, W = D.width;
  const goals = D.goals || Array.from({ length: S }, function (_, g) { return g; });
  const G = goals.length;
  const col = new Int32Array(S).fill(-1);
  goals.forEach(function (g, j) { col[g] = j; });
  const sampled = D.goals !== null && D.goals !== undefined;
  const equiv = decode(D.equiv, Uint8Array);
  const stays = decode(D.stays, Uint8Array);
  // Learned tables (the critic; for a TD run also the Monte Carlo critic) and exact references (the data policy's
  // log R; for a TD run first the target policy's): each a table (S, A, G), greedy actions (S, G), reach (S, G).
  function view(r) {
    return { key: r.key, label: r.label, note: r.note, table: decode(r.table, Float32Array),
             greedy: decode(r.greedy, Uint8Array), reach: decode(r.reach, Float32Array) };
  }
  const learnedViews = D.learned.map(view), refs = D.references.map(view);
  let L = learnedViews[0];  // the learned table on show (sel.learned)
  const cells = D.cells;
  const stateOf = new Int32Array(H * W).fill(-1);
  cells.forEach(function (rc, s) { stateOf[rc[0] * W + rc[1]] = s; });
  const DELTAS = [[-1, 0], [0, 1], [1, 0], [0, -1], [0, 0]];
  const GLYPHS = ["\u2191", "\u2192", "\u2193", "\u2190", "\u25cf"];
  const idx = function (s, a, g) { return (s * A + a) * G + col[g]; };  // g must be a goal column
  const cfg = D.config || {};
  const heldOut = new Set(D.held_out_goals || []);  // goals that were never a future in the training pairs
  const clampState = function (v, dflt) { return Number.isInteger(v) && v >= 0 && v < S ? v : dflt; };
  const sel = { s: clampState(cfg.state, 0), a: Number.isInteger(cfg.action) && cfg.action < A ? cfg.action : A - 1,
                g: clampState(cfg.goal, S - 1), ref: 0, learned: 0 };
  if (col[sel.g] < 0) sel.g = goals[G - 1];

  function fmt(v) { return Number.isFinite(v) ? v.toFixed(4) : (v < 0 ? "-inf" : (v > 0 ? "inf" : "nan")); }
  function pct(v) { return (100 * v).toFixed(1) + "%"; }
  function where(s) { return s + " (" + cells[s][0] + ", " + cells[s][1] + ")"; }

  // -- colours: one diverging scale (white at 0) for the three ratio maps, one sequential for reach ---------------
  const RDBU = [[33, 102, 172], [103, 169, 207], [209, 229, 240], [247, 247, 247], [253, 219, 199], [239, 138, 98],
                [178, 24, 43]];
  const GREENS = [[255, 255, 255], [199, 233, 192], [116, 196, 118], [35, 139, 69]];
  function ramp(stops, t) {  // t in [0, 1]
    const x = Math.max(0, Math.min(1, t)) * (stops.length - 1);
    const i = Math.min(stops.length - 2, Math.floor(x)), f = x - i;
    const c = stops[i].map(function (v, k) { return Math.round(v + f * (stops[i + 1][k] - v)); });
    return "rgb(" + c.join(",") + ")";
  }
  const LO = D.colour_range[0], HI = D.colour_range[1];
  function ratioColour(v) {
    if (v === -Infinity) return "#08163d";
    if (v === Infinity) return "#4d0010";
    const t = v < 0 ? -Math.min(1, v / LO) : Math.min(1, v / HI);
    return ramp(RDBU, (t + 1) / 2);
  }
  function reachColour(p) { return ramp(GREENS, p); }

  // -- SVG grids ---------------------------------------------------------------------------------------------------
  const NS = "http://www.w3.org/2000/svg";
  function el(tag, attrs, parent, ns) {
    const e = ns === false ? document.createElement(tag) : document.createElementNS(NS, tag);
    for (const k in attrs) e.setAttribute(k, attrs[k]);
    if (parent) parent.appendChild(e);
    return e;
  }
  // At least 8 px a cell on the course's maps; a large map (large_maze, 141 x 141) gets 210 px whatever its size.
  const CELL_PX = W > 26 || H > 26 ? 210 / Math.max(W, H) : Math.max(8, Math.floor(Math.min(210 / W, 210 / H)));
  function makeGrid(container, id, caption, onClick, onHover) {
    const wrap = el("div", { class: "map", id: id }, container, false);
    el("div", { class: "caption" }, wrap, false).textContent = caption;
    const svg = el("svg", { class: "grid", viewBox: "0 0 " + W + " " + H, width: W * CELL_PX, height: H * CELL_PX },
                   wrap);
    for (let r = 0; r < H; r++) {
      for (let c = 0; c < W; c++) {
        if (stateOf[r * W + c] < 0) el("rect", { class: "wall", x: c, y: r, width: 1, height: 1 }, svg);
      }
    }
    const rects = [], titles = [];
    for (let s = 0; s < S; s++) {
      const rect = el("rect", { class: "cell", x: cells[s][1], y: cells[s][0], width: 1, height: 1,
                                "data-state": s }, svg);
      titles.push(el("title", {}, rect));
      rects.push(rect);
    }
    const overlay = el("g", { "pointer-events": "none" }, svg);
    svg.addEventListener("click", function (ev) {
      const t = ev.target.closest("[data-state]");
      if (t) onClick(+t.getAttribute("data-state"), ev);
    });
    if (onHover) {
      svg.addEventListener("mousemove", function (ev) {
        const t = ev.target.closest("[data-state]");
        onHover(t ? +t.getAttribute("data-state") : null);
      });
      svg.addEventListener("mouseleave", function () { onHover(null); });
    }
    const sub = el("div", { class: "sub" }, wrap, false);
    return { svg: svg, rects: rects, titles: titles, overlay: overlay, sub: sub };
  }
  function outline(grid, s, cls) {
    el("rect", { class: cls, x: cells[s][1] + 0.08, y: cells[s][0] + 0.08, width: 0.84, height: 0.84 }, grid.overlay);
  }
  function heldOutMark(grid, g) {  // a triangle in the cell's top-left corner
    const x = cells[g][1], y = cells[g][0];
    el("path", { class: "held-out", d: "M " + x + " " + y + " h 0.42 L " + x + " " + (y + 0.42) + " Z",
                 "data-held-out": g }, grid.overlay);
  }
  function label(grid, s, text, colour) {
    const t = el("text", { class: "mark", x: cells[s][1] + 0.5, y: cells[s][0] + 0.52, fill: colour }, grid.overlay);
    t.textContent = text;
  }
  function drawAction(grid, s, a) {
    const x = cells[s][1] + 0.5, y = cells[s][0] + 0.5;
    if (stays[s * A + a]) {  // no move (stay, or a step into a wall): a dot, not an arrow into the wall
      el("circle", { class: "dot", cx: x, cy: y, r: 0.13, "data-state": s, "data-action": a }, grid.overlay);
      return;
    }
    const angle = [-90, 0, 90, 180][a];
    el("path", { class: "arrow", d: "M -0.3 0 L 0.28 0 M 0.06 -0.2 L 0.28 0 L 0.06 0.2",
                 transform: "translate(" + x + " " + y + ") rotate(" + angle + ")", "data-state": s,
                 "data-action": a }, grid.overlay);
  }

  // -- header: title, actions, references ---------------------------------------------------------------------------
  const kind = [cfg.parametrisation, cfg.loss].filter(Boolean).join(", ");
  const method = cfg.method || (D.metrics || {}).method;
  document.getElementById("title").textContent = "crl-compare: " + (cfg.impl ? cfg.impl + " " : "") +
    (method ? method + " " : "") + "critic" + (kind ? " (" + kind + ")" : "") +
    (cfg.layout ? " on " + cfg.layout : "") + ", \u03b3 = " + D.gamma;
  const actionButtons = D.action_names.map(function (name, a) {
    const b = el("button", { id: "action-" + a, type: "button", title: "action " + name + " (key " + (a + 1) + ")" },
                 document.getElementById("actions"), false);
    b.textContent = GLYPHS[a] + " " + name;
    b.addEventListener("click", function () { sel.a = a; update(); });
    return b;
  });
  function toggles(list, field, prefix, text) {
    if (list.length < 2) return [];
    return list.map(function (r, i) {
      const b = el("button", { id: prefix + r.key, type: "button", title: r.note },
                   document.getElementById("references"), false);
      b.textContent = text + r.label;
      b.addEventListener("click", function () { sel[field] = i; update(true); });
      return b;
    });
  }
  const learnedButtons = toggles(learnedViews, "learned", "learned-", "f: ");
  const refButtons = toggles(refs, "ref", "ref-", "log R: ");
  document.getElementById("help-ref").hidden = refs.length < 2;
  document.getElementById("help-learned").hidden = learnedViews.length < 2;

  // -- the ratio maps over goals (row 1) and the policy maps over starts (row 2) ------------------------------------
  let hoverGoal = null;
  const ratioRow = document.getElementById("ratio-maps");
  const chooseStart = function (s) { sel.s = s; update(); };
  const hover = function (g) { hoverGoal = g; updateReadout(); };
  const maps = {
    exact: makeGrid(ratioRow, "map-exact", "exact log R", chooseStart, hover),
    learned: makeGrid(ratioRow, "map-learned", "learned f", chooseStart, hover),
    diff: makeGrid(ratioRow, "map-diff", "difference f \u2212 log R", chooseStart, hover),
  };
  ratioLegend(ratioRow);
  const policyRow = document.getElementById("policy-maps");
  const chooseGoal = function (g) { if (col[g] >= 0) { sel.g = g; update(); } };  // only a goal column
  const pol = {
    learned: makeGrid(policyRow, "policy-learned", "greedy on learned f", chooseGoal),
    exact: makeGrid(policyRow, "policy-exact", "greedy on exact log R", chooseGoal),
  };
  reachLegend(policyRow);

  function colourBar(parent, id, colourAt, ticks, extra) {
    const h = Math.min(220, H * CELL_PX), w = 16, top = 22;
    const svg = el("svg", { class: "legend", id: id, width: 92, height: h + top + 36 }, parent);
    const n = 60;
    for (let i = 0; i < n; i++) {
      el("rect", { x: 4, y: top + (i * h) / n, width: w, height: h / n + 0.5, fill: colourAt(1 - i / (n - 1)) }, svg);
    }
    ticks.forEach(function (tk) {
      const y = top + (1 - tk[0]) * h;
      el("line", { x1: 4 + w, x2: 8 + w, y1: y, y2: y, stroke: "#111" }, svg);
      el("text", { x: 10 + w, y: y + 4 }, svg).textContent = tk[1];
    });
    el("text", { x: 0, y: 12, "font-weight": 600 }, svg).textContent = extra.title;
    if (extra.bottom) {
      el("rect", { x: 4, y: top + h + 10, width: w, height: 12, fill: extra.bottom[0] }, svg);
      el("text", { x: 10 + w, y: top + h + 20 }, svg).textContent = extra.bottom[1];
    }
  }
  function ratioLegend(parent) {
    // u in [0, 1] runs from LO (0) through 0 (0.5) to HI (1), as ratioColour does.
    const atU = function (u) { return ratioColour(u < 0.5 ? LO * (1 - 2 * u) : HI * (2 * u - 1)); };
    const ticks = [[1, "\u2265 " + HI.toFixed(1)], [0.75, (HI / 2).toFixed(1)], [0.5, "0"],
                   [0.25, (LO / 2).toFixed(1)], [0, "\u2264 " + LO.toFixed(1)]];
    colourBar(parent, "ratio-legend", atU, ticks, { title: "log ratio", bottom: ["#08163d", "-inf"] });
  }
  function reachLegend(parent) {
    const ticks = [[1, "1"], [0.5, "0.5"], [0, "0"]];
    colourBar(parent, "reach-legend", reachColour, ticks, { title: "reach prob." });
    const note = el("div", { class: "note" }, parent, false);
    note.innerHTML = "<span style='color:#d6007a;font-weight:700'>\u25a1</span> disagreement<br>\u25cf no move<br>" +
                     "<b>G</b> goal" + (heldOut.size ? "<br><span class='held-out-key'>\u25e4</span> held-out goal" : "");
  }

  function updateRatioMaps() {
    const r = refs[sel.ref], s = sel.s, a = sel.a;
    for (let g = 0; g < S; g++) {
      if (col[g] < 0) {  // not among the sampled goals
        for (const k in maps) {
          maps[k].rects[g].setAttribute("fill", "#d9d9d9");
          maps[k].rects[g].setAttribute("data-value", "");
          maps[k].titles[g].textContent = "state " + where(g) + ": not among the sampled goals";
        }
        continue;
      }
      const e = r.table[idx(s, a, g)], f = L.table[idx(s, a, g)], d = f - e;
      const values = { exact: e, learned: f, diff: d };
      for (const k in maps) {
        const shown = fmt(values[k]);
        maps[k].rects[g].setAttribute("fill", ratioColour(values[k]));
        maps[k].rects[g].setAttribute("data-value", shown);
        maps[k].titles[g].textContent = "goal " + where(g) + ": " + maps[k].svg.parentNode.firstChild.textContent +
                                        " = " + shown;
      }
    }
    for (const k in maps) {
      maps[k].overlay.replaceChildren();
      heldOut.forEach(function (g) { heldOutMark(maps[k], g); });
      if (sampled && CELL_PX < 8) {  // cells of a pixel or two: a ring shows where each sampled goal is
        goals.forEach(function (g) {
          el("circle", { class: "goal-ring", cx: cells[g][1] + 0.5, cy: cells[g][0] + 0.5, r: 6 / CELL_PX,
                         "data-goal": g }, maps[k].overlay);
        });
      }
      outline(maps[k], s, "sel-s");
      label(maps[k], s, "s", "#000");
      if (sel.g !== s) outline(maps[k], sel.g, "sel-g");
    }
    document.getElementById("ratio-heading").textContent = "from s = " + where(s) + ", action a = " +
      D.action_names[a] + (sampled ? ": the " + G + " sampled goals g  (" : ": every goal g  (") + (learnedViews.length > 1 ? L.label + " against " : "exact: ") +
      r.label + ")";
  }

  function updatePolicyMaps() {
    const r = refs[sel.ref], g = sel.g;
    const views = { learned: L, exact: r };
    let disagree = 0;
    for (const k in pol) pol[k].overlay.replaceChildren();
    for (let s = 0; s < S; s++) {
      const aL = L.greedy[s * G + col[g]], aE = r.greedy[s * G + col[g]];
      const differ = s !== g && equiv[s * A + aL] !== equiv[s * A + aE];  // at g no arrow is drawn
      disagree += differ ? 1 : 0;
      for (const k in pol) {
        const v = views[k], act = v.greedy[s * G + col[g]], p = v.reach[s * G + col[g]];
        pol[k].rects[s].setAttribute("fill", reachColour(p));
        pol[k].rects[s].setAttribute("data-value", p.toFixed(4));
        pol[k].rects[s].setAttribute("data-disagree", differ ? "1" : "0");
        pol[k].titles[s].textContent = "start " + where(s) + ": greedy " + D.action_names[act] + ", reach " +
                                       p.toFixed(4);
        if (s !== g) drawAction(pol[k], s, act);
        if (differ) outline(pol[k], s, "disagree");
      }
    }
    for (const k in pol) {
      label(pol[k], g, "G", "#000");
      const v = views[k];
      let total = 0;
      for (let s = 0; s < S; s++) if (s !== g) total += v.reach[s * G + col[g]];
      pol[k].sub.textContent = "mean reach to g: " + pct(S > 1 ? total / (S - 1) : 1);
    }
    const heading = document.getElementById("policy-heading");
    heading.textContent = "goal g = " + where(g) + (sampled ? " (one of " + G + " sampled goals)" : "") + ": greedy action from every start, over the exact probability " +
      "of reaching g within " + D.horizon + " steps (" + (learnedViews.length > 1 ? L.label + " against " : "exact: ") + r.label + "); disagree at " + disagree + " of " + (S - 1) + " starts";
    heading.setAttribute("data-disagree", disagree);
    heading.setAttribute("data-held-out", heldOut.has(g) ? "1" : "0");
    if (heldOut.has(g)) heading.textContent = "held-out " + heading.textContent;
  }

  function updateReadout() {
    // Rows: the three quantities; columns: the selected goal and the goal under the pointer (if any).
    const r = refs[sel.ref], s = sel.s, a = sel.a;
    const shownGoals = hoverGoal === null || col[hoverGoal] < 0 ? [sel.g] : [sel.g, hoverGoal];
    const cols = shownGoals.map(function (g) {
      const e = r.table[idx(s, a, g)], f = L.table[idx(s, a, g)];
      return { g: g, exact: e, learned: f, diff: f - e };
    });
    const ids = ["readout-selected", "readout-hover"];
    let html = "<table><tr><td></td>";
    cols.forEach(function (c, j) {
      html += "<td class='num'>" + (j ? "pointer" : "selected") + " g = " + where(c.g) + "</td>";
    });
    html += "</tr>";
    [["exact", "exact log R"], ["learned", "learned f"], ["diff", "f − log R"]].forEach(function (q) {
      html += "<tr><td>" + q[1] + "</td>";
      cols.forEach(function (c, j) {
        html += "<td class='num' id='" + ids[j] + "-" + q[0] + "'>" + fmt(c[q[0]]) + "</td>";
      });
      html += "</tr>";
    });
    document.getElementById("readout").innerHTML = html + "</table><div class='note'>" + r.note + "</div>";
  }

  // -- scatter: all (s, a, g) on one canvas; the current (s, a) highlighted, the selected triple ringed ------------
  const canvas = document.getElementById("scatter"), tooltip = document.getElementById("tooltip");
  const CW = canvas.width, CH = canvas.height, dpr = window.devicePixelRatio || 1;
  canvas.style.width = CW + "px"; canvas.style.height = CH + "px";
  canvas.width = CW * dpr; canvas.height = CH * dpr;
  const ctx = canvas.getContext("2d");
  const M = { l: 46, r: 8, t: 8, b: 34 };
  const N = S * A * G;
  const px = new Float32Array(N), py = new Float32Array(N);
  let background = null;
  function layoutScatter() {
    const r = refs[sel.ref];
    let lo = Infinity, hi = -Infinity;
    for (let i = 0; i < N; i++) {
      const e = r.table[i], f = L.table[i];
      if (Number.isFinite(e)) { lo = Math.min(lo, e, f); hi = Math.max(hi, e, f); }
    }
    if (!(hi > lo)) { lo -= 1; hi += 1; }
    const pad = 0.03 * (hi - lo); lo -= pad; hi += pad;
    const X = function (v) { return M.l + ((v - lo) / (hi - lo)) * (CW - M.l - M.r); };
    const Y = function (v) { return CH - M.b - ((v - lo) / (hi - lo)) * (CH - M.t - M.b); };
    for (let i = 0; i < N; i++) {
      const e = r.table[i];
      px[i] = Number.isFinite(e) ? X(e) : NaN; py[i] = Number.isFinite(e) ? Y(L.table[i]) : NaN;
    }
    background = document.createElement("canvas");
    background.width = CW * dpr; background.height = CH * dpr;
    const b = background.getContext("2d");
    b.scale(dpr, dpr);
    b.fillStyle = "#fff"; b.fillRect(0, 0, CW, CH);
    b.strokeStyle = "#999"; b.beginPath(); b.moveTo(X(lo), Y(lo)); b.lineTo(X(hi), Y(hi)); b.stroke();
    b.fillStyle = "rgba(60, 60, 60, 0.16)";
    for (let i = 0; i < N; i++) if (px[i] === px[i]) b.fillRect(px[i] - 1, py[i] - 1, 2, 2);
    b.fillStyle = "#111"; b.font = "12px sans-serif"; b.textAlign = "center";
    const step = niceStep((hi - lo) / 5);
    for (let v = Math.ceil(lo / step) * step; v <= hi; v += step) {
      b.fillText(v.toFixed(step < 1 ? 1 : 0), X(v), CH - M.b + 14);
      b.textAlign = "right"; b.fillText(v.toFixed(step < 1 ? 1 : 0), M.l - 4, Y(v) + 4); b.textAlign = "center";
    }
    b.font = "13px sans-serif";
    b.fillText("exact log R (" + r.label + ")", (M.l + CW - M.r) / 2, CH - 4);
    b.save(); b.translate(12, (M.t + CH - M.b) / 2); b.rotate(-Math.PI / 2); b.fillText("learned f", 0, 0);
    b.restore();
  }
  function niceStep(raw) {
    const p = Math.pow(10, Math.floor(Math.log10(raw))), m = raw / p;
    return (m < 1.5 ? 1 : m < 3.5 ? 2 : m < 7.5 ? 5 : 10) * p;
  }
  function drawScatter() {
    ctx.setTransform(1, 0, 0, 1, 0, 0);
    ctx.drawImage(background, 0, 0);
    ctx.scale(dpr, dpr);
    ctx.fillStyle = "#e66101";
    for (let j = 0; j < G; j++) {
      const i = (sel.s * A + sel.a) * G + j;
      if (px[i] === px[i]) ctx.fillRect(px[i] - 2, py[i] - 2, 4, 4);
    }
    const i = idx(sel.s, sel.a, sel.g);
    if (px[i] === px[i]) {
      ctx.strokeStyle = "#000"; ctx.lineWidth = 2;
      ctx.beginPath(); ctx.arc(px[i], py[i], 6, 0, 2 * Math.PI); ctx.stroke();
    }
  }
  function nearest(x, y) {
    let best = -1, bestD = 64;  // within 8 px
    for (let i = 0; i < N; i++) {
      const dx = px[i] - x, dy = py[i] - y, d = dx * dx + dy * dy;
      if (d < bestD) { bestD = d; best = i; }
    }
    return best;
  }
  function triple(i) { const j = i % G, sa = (i - j) / G; return [Math.floor(sa / A), sa % A, goals[j]]; }
  function pointer(ev) {
    const box = canvas.getBoundingClientRect();
    return nearest(ev.clientX - box.left, ev.clientY - box.top);
  }
  canvas.addEventListener("mousemove", function (ev) {
    const i = pointer(ev);
    if (i < 0) { tooltip.hidden = true; return; }
    const t = triple(i);
    tooltip.hidden = false;
    tooltip.setAttribute("data-triple", t.join(","));
    tooltip.innerHTML = "s = " + where(t[0]) + ", a = " + D.action_names[t[1]] + ", g = " + where(t[2]) +
      "<br>exact " + fmt(refs[sel.ref].table[i]) + ", learned " + fmt(L.table[i]);
    // Right of the point if it fits inside the canvas, else left of it (never past the page's edge).
    const w = tooltip.offsetWidth;
    tooltip.style.left = (px[i] + 10 + w <= CW ? px[i] + 10 : Math.max(0, px[i] - 10 - w)) + "px";
    tooltip.style.top = Math.max(py[i] - 44, 0) + "px";
  });
  canvas.addEventListener("mouseleave", function () { tooltip.hidden = true; });
  canvas.addEventListener("click", function (ev) {
    const i = pointer(ev);
    if (i < 0) return;
    const t = triple(i);
    sel.s = t[0]; sel.a = t[1]; sel.g = t[2];
    update();
  });

  // -- summary: metrics.json and the configuration ------------------------------------------------------------------
  function summary() {
    const labels = {
      pearson: "Pearson (weighted)", spearman: "Spearman (weighted)", excess_loss: "excess loss",
      loss_learned: "loss, learned f", loss_bayes_optimal: "loss, Bayes-opt.",
      reach_rate_learned: "reach, greedy f", reach_rate_exact_ratio: "reach, greedy exact",
      reach_rate_optimal: "reach, optimal", train_seconds: "seconds, training", total_seconds: "seconds, total",
      n_states: "states S", n_actions: "actions A",
    };
    const flat = [];
    (function walk(obj, prefix) {
      for (const k in obj) {
        const v = obj[k];
        if (v !== null && typeof v === "object" && !Array.isArray(v)) walk(v, prefix + k + ".");
        else flat.push([prefix + k, v]);
      }
    })(D.metrics || {}, "");
    const show = function (k, v) {
      if (typeof v !== "number") return String(v);
      if (/excess_loss|reach_rate/.test(k)) return pct(v);
      if (/seconds/.test(k)) return v.toFixed(1);
      return Number.isInteger(v) ? String(v) : v.toFixed(4);
    };
    let html = "<h2>metrics.json</h2><div class='metrics'>";
    flat.forEach(function (kv) {
      html += "<span>" + (labels[kv[0]] || kv[0]) + "</span><span class='num' data-key='" + kv[0] + "'>" +
              show(kv[0], kv[1]) + "</span>";
    });
    document.getElementById("summary").innerHTML = html + "</div>";
    html = "<h2>configuration</h2><div class='config'>";
    for (const k in cfg) html += "<span>" + k + " <b>" + String(cfg[k]) + "</b></span> ";
    document.getElementById("config").innerHTML = html + "</div>";
  }

  // -- keyboard: arrows move s (shift: g) to the next free cell that way; digits pick the action; r the reference
  function move(s, dir) {
    let r = cells[s][0], c = cells[s][1];
    for (;;) {
      r += DELTAS[dir][0]; c += DELTAS[dir][1];
      if (r < 0 || r >= H || c < 0 || c >= W) return s;
      if (stateOf[r * W + c] >= 0) return stateOf[r * W + c];
    }
  }
  document.addEventListener("keydown", function (ev) {
    const dirs = { ArrowUp: 0, ArrowRight: 1, ArrowDown: 2, ArrowLeft: 3 };
    if (ev.key in dirs) {
      ev.preventDefault();
      if (ev.shiftKey) {  // the next goal column that way (on a run on sampled goals, the next sampled goal)
        let g = sel.g;
        for (let next = move(g, dirs[ev.key]); next !== g; next = move(g, dirs[ev.key])) {
          g = next;
          if (col[g] >= 0) { sel.g = g; break; }
        }
      } else sel.s = move(sel.s, dirs[ev.key]);
      update();
    } else if (/^[1-9]$/.test(ev.key) && +ev.key <= A) {
      sel.a = +ev.key - 1; update();
    } else if ((ev.key === "r" || ev.key === "R") && refs.length > 1) {
      sel.ref = (sel.ref + 1) % refs.length; update(true);
    } else if ((ev.key === "l" || ev.key === "L") && learnedViews.length > 1) {
      sel.learned = (sel.learned + 1) % learnedViews.length; update(true);
    }
  });

  function update(referenceChanged) {
    L = learnedViews[sel.learned];
    if (referenceChanged || background === null) layoutScatter();
    learnedButtons.forEach(function (b, i) { b.classList.toggle("active", i === sel.learned); });
    actionButtons.forEach(function (b, a) { b.classList.toggle("active", a === sel.a); });
    refButtons.forEach(function (b, i) { b.classList.toggle("active", i === sel.ref); });
    updateRatioMaps();
    updatePolicyMaps();
    updateReadout();
    drawScatter();
  }

  summary();
  update(true);
  // For tests and for the console: the selection, and where a triple sits on the scatter (CSS pixels).
  window.crlExplorer = {
    state: function () {
      return { s: sel.s, a: sel.a, g: sel.g, reference: refs[sel.ref].key, learned: L.key };
    },
    select: function (s, a, g) { sel.s = s; sel.a = a; if (col[g] >= 0) sel.g = g; update(); },
    scatterPixel: function (s, a, g) { if (col[g] < 0) return null; const i = idx(s, a, g); return [px[i], py[i]]; },
    goals: goals.slice(),
    ready: true,
  };
})();
