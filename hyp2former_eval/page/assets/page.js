// The results page's script (hyp2former_eval.page.render inlines it): renders the rows of the
// inline data a page at a time, sorts and filters them, keeps the view in the address's fragment.
"use strict";
const D = JSON.parse(document.getElementById("data").textContent);
const R = D.runs.length, TWO = R > 1;
const $ = (id) => document.getElementById(id);
const fmt = (v, d = 1) => (v === null || v === undefined || Number.isNaN(v)) ? "\u2014" : v.toFixed(d);
const sgn = (v) => (v === null || v === undefined) ? "\u2014" : (v > 0 ? "+" : "") + v.toFixed(1);
const cls = (v) => (v === null || v === undefined || v === 0) ? "" : (v > 0 ? "pos" : "neg");
const esc = (s) => String(s).replace(/[&<>"]/g, (c) => ({"&": "&amp;", "<": "&lt;", ">": "&gt;", "\"": "&quot;"})[c]);
window.picturesLoaded = 0; window.picturesFailed = [];
const fuCount = (run) => Object.values(run.false_unknowns).reduce((a, b) => a + b, 0);
const SORTS = [];
if (TWO) {
  SORTS.push(["d_unk", "\u0394PQ unknown (" + D.runs[R - 1] + " \u2212 " + D.runs[0] + ")", (r) => r.d_unk]);
  SORTS.push(["d_known", "\u0394PQ known", (r) => r.d_known]);
}
D.runs.forEach((n, k) => {
  SORTS.push(["pq_unk" + k, "PQ unknown, " + n, (r) => r.runs[k].PQ_unk]);
  SORTS.push(["pq_known" + k, "PQ known, " + n, (r) => r.runs[k].PQ_known]);
  SORTS.push(["fu" + k, "false unknowns, " + n, (r) => fuCount(r.runs[k])]);
  SORTS.push(["claimed" + k, "claimed unknowns, " + n, (r) => r.runs[k].claimed]);
});
SORTS.push(["name", "image name", (r) => r.name]);
const SORT = Object.fromEntries(SORTS.map((s) => [s[0], s]));
const state = {sort: TWO ? "d_unk" : "pq_unk0", dir: "desc", cls: "", fu: false, claimed: false, differ: false, q: "", page: 0};

function readHash() {
  const h = new URLSearchParams(location.hash.slice(1));
  if (h.has("sort") && SORT[h.get("sort")]) state.sort = h.get("sort");
  if (h.get("dir") === "asc" || h.get("dir") === "desc") state.dir = h.get("dir");
  if (h.has("cls")) state.cls = h.get("cls");
  for (const k of ["fu", "claimed", "differ"]) if (h.has(k)) state[k] = h.get(k) === "1";
  if (h.has("q")) state.q = h.get("q");
  if (h.has("page")) state.page = Math.max(0, parseInt(h.get("page"), 10) || 0);
}
function writeHash() {
  const h = new URLSearchParams({sort: state.sort, dir: state.dir, cls: state.cls, fu: +state.fu,
                                 claimed: +state.claimed, differ: +state.differ, q: state.q, page: state.page});
  history.replaceState(null, "", "#" + h.toString());
}
function visible() {
  const q = state.q.toLowerCase();
  return D.rows.filter((r) =>
    (!state.cls || (state.cls === "(none)" ? r.classes.length === 0 : r.classes.includes(state.cls))) &&
    (!state.fu || r.runs.some((x) => fuCount(x) > 0)) &&
    (!state.claimed || r.runs.some((x) => x.claimed > 0)) &&
    (!state.differ || (r.d_unk !== null && r.d_unk !== 0)) &&
    (!q || r.name.toLowerCase().includes(q)));
}
function ordered(rows) {
  const key = SORT[state.sort][2], sign = state.dir === "asc" ? 1 : -1;
  return rows.map((r, i) => [key(r), i, r]).sort((a, b) => {
    const an = a[0] === null || a[0] === undefined, bn = b[0] === null || b[0] === undefined;
    if (an || bn) return an === bn ? a[1] - b[1] : (an ? 1 : -1);  // undefined values last either way
    if (a[0] < b[0]) return -sign;
    if (a[0] > b[0]) return sign;
    return a[1] - b[1];
  }).map((x) => x[2]);
}
function picture(r, file, label) {
  if (!file) return "<td class=\"muted\">\u2014</td>";
  const src = D.pictures_dir + "/" + file;
  return "<td><a href=\"" + esc(src) + "\" target=\"_blank\"><img loading=\"lazy\" width=\"" + r.size[1] +
         "\" height=\"" + r.size[0] + "\" alt=\"" + esc(label) + "\" src=\"" + esc(src) + "\"></a></td>";
}
function runCell(run) {
  const places = Object.entries(run.false_unknowns).map((e) => e[0] + " " + e[1]).join(", ");
  return "<div class=\"m\">PQ unk " + fmt(run.PQ_unk) + " \u00b7 known " + fmt(run.PQ_known) + "</div>" +
         "<div class=\"m tag\">unknown TP " + run.TP_unk + " FP " + run.FP_unk + " FN " + run.FN_unk + "</div>" +
         (places ? "<div class=\"tag\">false unknowns: " + esc(places) + "</div>" : "") +
         (run.claimed ? "<div class=\"tag\">claimed: " + run.claimed + "</div>" : "") +
         (run.found.length ? "<div class=\"tag\">found: " + esc(run.found.join(", ")) + "</div>" : "");
}
function header() {
  const cols = [["", "image"]];
  if (D.has_input) cols.push(["", "input"]);
  cols.push(["", "ground truth"]);
  D.runs.forEach((n, k) => cols.push(["pq_unk" + k, n]));
  if (TWO) cols.push(["d_unk", "\u0394 unknown / known"]);
  $("head").innerHTML = cols.map((c) => c[0] ? "<th data-sort=\"" + c[0] + "\">" + esc(c[1]) + "</th>"
                                             : "<th>" + esc(c[1]) + "</th>").join("");
  for (const th of document.querySelectorAll("#head th[data-sort]")) {
    th.addEventListener("click", () => {
      state.dir = state.sort === th.dataset.sort && state.dir === "desc" ? "asc" : "desc";
      state.sort = th.dataset.sort; state.page = 0; render();
    });
  }
}
function summary() {
  const t = D.table, b = t.bootstrap;
  let h = "<table><tr><th>metric</th>" + t.runs.map((r) => "<th>" + esc(r.name) + "</th>").join("") +
          (t.paired ? "<th>" + esc(t.runs[R - 1].name) + " \u2212 " + esc(t.runs[0].name) + " (paired)</th><th>sign changes</th>" : "") + "</tr>";
  for (const [k, label] of t.keys) {
    h += "<tr><td>" + esc(label) + "</td>" + t.runs.map((r) => "<td class=\"m\">" + fmt(r.values[k]) +
         (r.intervals[k] ? " <span class=\"muted\">[" + fmt(r.intervals[k][0]) + ", " + fmt(r.intervals[k][1]) + "]</span>" : "") +
         "</td>").join("");
    if (t.paired) {
      const p = t.paired[k];
      h += p ? "<td class=\"m " + (p.low > 0 ? "pos" : p.high < 0 ? "neg" : "") + "\">" + sgn(p.difference) +
               " <span class=\"muted\">[" + sgn(p.low) + ", " + sgn(p.high) + "]</span></td><td class=\"m\">" +
               p.sign_changes.toFixed(3) + "</td>" : "<td></td><td></td>";
    }
    h += "</tr>";
  }
  if (Object.keys(t.runs[0].false_unknowns).length) {
    h += "<tr><td>false unknowns</td>" + t.runs.map((r) => "<td class=\"m\">" +
         Object.entries(r.false_unknowns).filter((e) => e[1]).map((e) => e[0] + " " + e[1]).join("<br>") +
         "</td>").join("") + (t.paired ? "<td></td><td></td>" : "") + "</tr>";
    h += "<tr><td>claimed unknowns</td>" + t.runs.map((r) => "<td class=\"m\">" + r.claimed[0] + " / " +
         r.claimed[1] + "</td>").join("") + (t.paired ? "<td></td><td></td>" : "") + "</tr>";
  }
  h += "</table>";
  const classes = Object.keys(t.runs[0].recall);
  if (classes.length) {  // per held-out class, folded: it can be long
    h += "<details id=\"recall\"><summary>unknown recall per held-out class (" + classes.length +
         ")</summary><table><tr><th>class</th>" + t.runs.map((r) => "<th>" + esc(r.name) + "</th>").join("") + "</tr>";
    for (const c of classes) {
      h += "<tr><td>" + esc(c) + "</td>" + t.runs.map((r) => {
        const v = r.recall[c] || [0, 0];
        return "<td class=\"m\">" + (v[1] ? (100 * v[0] / v[1]).toFixed(1) : "\u2014") +
               " <span class=\"muted\">(" + v[0] + "/" + v[1] + ")</span></td>";
      }).join("") + "</tr>";
    }
    h += "</table></details>";
  }
  if (b) h += "<p class=\"muted\">Intervals: " + (100 * b.ci) + " % percentile bootstrap over " + b.images +
              " images, " + b.resamples + " resamples, seed " + b.seed + (t.paired ? "; the difference's interval pairs the runs on each resample" : "") + ".</p>";
  $("summary").innerHTML = h;
}
function render() {
  const rows = ordered(visible());
  const pages = Math.max(1, Math.ceil(rows.length / D.page_size));
  state.page = Math.min(state.page, pages - 1);
  const first = state.page * D.page_size, shown = rows.slice(first, first + D.page_size);
  const body = $("body");
  body.innerHTML = shown.map((r) => {
    let tr = "<tr data-id=\"" + esc(r.id) + "\"><td><div class=\"name\">" + esc(r.name) + "</div>" +
             (r.classes.length ? "<div class=\"tag\">held out: " + esc(r.classes.join(", ")) + "</div>" : "") + "</td>";
    if (D.has_input) tr += picture(r, r.pictures.input, "input");
    tr += picture(r, r.pictures.gt, "ground truth");
    r.runs.forEach((run, k) => { tr += picture(r, r.pictures["run" + k], D.runs[k]).replace("</td>", runCell(run) + "</td>"); });
    if (TWO) tr += "<td class=\"m\"><div class=\"" + cls(r.d_unk) + "\" data-field=\"d_unk\">unk " + sgn(r.d_unk) +
                   "</div><div class=\"" + cls(r.d_known) + "\">known " + sgn(r.d_known) + "</div></td>";
    return tr + "</tr>";
  }).join("");
  for (const img of body.querySelectorAll("img")) {
    img.addEventListener("load", () => { window.picturesLoaded += 1; });
    img.addEventListener("error", () => { window.picturesFailed.push(img.getAttribute("src")); });
  }
  $("count").textContent = rows.length + " of " + D.rows.length + " images";
  $("pageinfo").textContent = rows.length ? " rows " + (first + 1) + "\u2013" + (first + shown.length) + " " : " none ";
  $("prev").disabled = state.page === 0; $("next").disabled = state.page >= pages - 1;
  $("sort").value = state.sort; $("dir").textContent = state.dir === "desc" ? "descending" : "ascending";
  $("cls").value = state.cls; $("fu").checked = state.fu; $("claimed").checked = state.claimed;
  $("differ").checked = state.differ; $("q").value = state.q;
  document.body.dataset.shown = String(rows.length);
  writeHash();
  document.body.dataset.ready = "1";
}
function init() {
  document.title = D.title; $("title").textContent = D.title;
  $("about").textContent = D.about;
  $("sort").innerHTML = SORTS.map((s) => "<option value=\"" + s[0] + "\">" + esc(s[1]) + "</option>").join("");
  $("cls").innerHTML += D.classes.map((c) => "<option value=\"" + esc(c) + "\">" + esc(c) + "</option>").join("") +
                        "<option value=\"(none)\">(no held-out class)</option>";
  if (!TWO) $("differ-box").style.display = "none";
  readHash(); header(); summary();
  $("sort").addEventListener("change", () => { state.sort = $("sort").value; state.page = 0; render(); });
  $("dir").addEventListener("click", () => { state.dir = state.dir === "desc" ? "asc" : "desc"; state.page = 0; render(); });
  $("cls").addEventListener("change", () => { state.cls = $("cls").value; state.page = 0; render(); });
  for (const k of ["fu", "claimed", "differ"]) $(k).addEventListener("change", () => { state[k] = $(k).checked; state.page = 0; render(); });
  $("q").addEventListener("input", () => { state.q = $("q").value; state.page = 0; render(); });
  $("prev").addEventListener("click", () => { state.page -= 1; render(); window.scrollTo(0, 0); });
  $("next").addEventListener("click", () => { state.page += 1; render(); window.scrollTo(0, 0); });
  render();
}
init();
