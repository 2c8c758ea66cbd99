// ftpgcs's live map: draws the server's snapshot, then applies its deltas (Server-Sent Events).
// Read-only: the page sends nothing but GET requests to the server that served it.
"use strict";

(function () {
  const SILENT_S = 5;
  const CANVAS_OVER = 1500; // sensors past which disks go on one canvas (SVG gets slow)
  const ROUTES_CANVAS_OVER = 20; // vehicles past which routes and tracks go on a canvas
  const SVG_NS = "http://www.w3.org/2000/svg";

  window.ftpgcsUpdates = 0;

  const map = L.map("map", { zoomSnap: 0.25, preferCanvas: false });
  L.control.scale({ imperial: false, maxWidth: 160 }).addTo(map);
  map.setView([0, 0], 2);
  window.ftpgcsMap = map; // the Leaflet map, for tests that point at a place on it

  let view = null; // everything drawn for one scene

  function el(tag, attrs, text) {
    const node = document.createElement(tag);
    for (const [k, v] of Object.entries(attrs || {})) node.setAttribute(k, v);
    if (text !== undefined) node.textContent = text;
    return node;
  }

  function seconds(s) {
    if (s === null || s === undefined) return "-";
    return Math.round(s) + " s";
  }

  function clock(t) {
    if (t === null || t === undefined) return "";
    const whole = Math.max(0, Math.round(t));
    const h = Math.floor(whole / 3600), m = Math.floor((whole % 3600) / 60), s = whole % 60;
    const mm = String(m).padStart(2, "0"), ss = String(s).padStart(2, "0");
    return h ? `T+${h}:${mm}:${ss}` : `T+${mm}:${ss}`;
  }

  function fillFor(f) {
    if (!(f > 0)) return "#b8b8b8";
    if (f >= 1) return "#2ca02c";
    return `hsl(${Math.round(20 + 80 * f)}, 75%, 50%)`; // orange towards green
  }

  function pixelsPerMetre(scene) {
    // Screen pixels per metre, measured north-south at the base (one scale for the field).
    const base = L.latLng(scene.base);
    return map.latLngToLayerPoint(base).y -
      map.latLngToLayerPoint([base.lat + 1 / 111320, base.lng]).y;
  }

  // Past CANVAS_OVER sensors the disks are not Leaflet layers (some 100 us each to add) but
  // one pass over a canvas that Leaflet's own renderer places, sizes and redraws on moves.
  const DiskCanvas = L.Canvas.extend({
    setDisks: function (scene, disks) { this._scene = scene; this._disks = disks; },
    _draw: function () {
      const ctx = this._ctx, map = this._map, scene = this._scene;
      if (!scene) return;
      const perM = pixelsPerMetre(scene);
      const r = scene.radius_m * perM, rr = scene.robust_radius_m * perM;
      const robust = scene.robust_radius_m < scene.radius_m - 0.01 && rr > 2;
      ctx.save();
      ctx.lineWidth = 1;
      for (let i = 0; i < this._disks.length; i++) {
        const s = scene.sensors[i], f = this._disks[i].fraction;
        const p = map.latLngToLayerPoint([s[1], s[2]]);
        ctx.beginPath();
        ctx.arc(p.x, p.y, Math.max(r, 1), 0, 2 * Math.PI);
        ctx.globalAlpha = 0.35;
        ctx.fillStyle = fillFor(f);
        ctx.fill();
        ctx.globalAlpha = 1;
        ctx.strokeStyle = f >= 1 ? "#2ca02c" : "#777";
        ctx.stroke();
        if (robust) {
          ctx.setLineDash([3, 3]);
          ctx.beginPath();
          ctx.arc(p.x, p.y, rr, 0, 2 * Math.PI);
          ctx.stroke();
          ctx.setLineDash([]);
        }
      }
      ctx.restore();
    },
    redrawAll: function () { if (this._map) { this._redrawBounds = null; this._redraw(); } },
  });

  function nearestSensor(scene, latlng) {
    // For the canvas's tooltip: the disk under the pointer, if any (a scan: 10,000 is quick).
    const p = map.latLngToLayerPoint(latlng);
    let best = -1, bestD = scene.radius_m * pixelsPerMetre(scene);
    for (let i = 0; i < scene.sensors.length; i++) {
      const q = map.latLngToLayerPoint([scene.sensors[i][1], scene.sensors[i][2]]);
      const d = Math.hypot(q.x - p.x, q.y - p.y);
      if (d <= bestD) { best = i; bestD = d; }
    }
    return best;
  }

  // -- the scene: drawn once per snapshot --------------------------------------------------

  function clearView() {
    if (!view) return;
    for (const layer of view.all) {
      if (layer instanceof L.Layer) map.removeLayer(layer);
      else layer.remove();
    }
    document.querySelector("#vehicles tbody").replaceChildren();
    document.getElementById("events").replaceChildren();
    view = null;
  }

  function drawScene(scene, tiles, fit) {
    clearView();
    const all = [];
    const add = (layer) => { layer.addTo(map); all.push(layer); return layer; };
    if (tiles && tiles.url) add(L.tileLayer(tiles.url, { attribution: tiles.attribution || "" }));
    for (const line of scene.grid.lines) {
      add(L.polyline(line, { color: "#c9c9c0", weight: 1, interactive: false, className: "grid" }));
    }
    const n = scene.sensors.length;
    const disks = [];
    let canvas = null;
    if (n > CANVAS_OVER) {
      for (let i = 0; i < n; i++) disks.push({ disk: null, path: null, fraction: 0 });
      canvas = add(new DiskCanvas({ padding: 0.2 }));
      canvas.setDisks(scene, disks);
      const tip = L.tooltip({ sticky: true });
      const hover = (e) => {
        const i = nearestSensor(scene, e.latlng);
        if (i < 0) { map.closeTooltip(tip); return; }
        const [id, lat, lon, data] = scene.sensors[i];
        tip.setLatLng([lat, lon]).setContent(el("span", {}, `${id}: ${tipText(i, data)}`));
        if (!map.hasLayer(tip)) map.openTooltip(tip);
      };
      map.on("mousemove", hover);
      all.push({ remove: () => { map.off("mousemove", hover); map.closeTooltip(tip); } });
    }
    const renderer = L.svg();
    // One group and one tooltip for every disk: 10,000 tooltips would cost seconds.
    const sensorLayer = add(L.featureGroup());
    sensorLayer.bindTooltip((layer) => {
      const i = layer.options.sensor;
      const [id, , , data] = scene.sensors[i];
      return el("span", {}, `${id}: ${tipText(i, data)}`);
    }, { sticky: true });
    for (let i = 0; i < (canvas ? 0 : n); i++) {
      const [id, lat, lon] = scene.sensors[i];
      const disk = L.circle([lat, lon], {
        radius: scene.radius_m, renderer, weight: 1, color: "#777", fillColor: fillFor(0),
        fillOpacity: 0.35, className: "sensor-disk", sensor: i,
      });
      disk.addTo(sensorLayer);
      if (scene.robust_radius_m < scene.radius_m - 0.01) {
        L.circle([lat, lon], {
          radius: scene.robust_radius_m, renderer, weight: 1, color: "#777", dashArray: "3 3",
          fill: false, interactive: false, className: "robust-disk",
        }).addTo(sensorLayer);
      }
      const path = disk.getElement && disk.getElement();
      if (path) {
        path.setAttribute("data-sensor", id);
        path.setAttribute("data-fraction", "0.000");
      }
      disks.push({ disk, path, fraction: 0 });
    }
    const base = add(L.marker(scene.base, {
      icon: L.divIcon({ className: "base-icon", iconSize: [10, 10] }), title: "base",
    }));
    base.bindTooltip("base");
    const vehicles = {};
    const tbody = document.querySelector("#vehicles tbody");
    // A hundred dashed SVG routes cost seconds to paint without a GPU; one canvas does not.
    const lines = scene.vehicles.length > ROUTES_CANVAS_OVER ? L.canvas({ padding: 0.2 }) : renderer;
    for (const v of scene.vehicles) {
      vehicles[v.vehicle] = makeVehicle(v, add, tbody, lines);
    }
    view = { scene, all, add, disks, canvas, vehicles, collected: 0 };
    document.getElementById("title").textContent = scene.title;
    document.getElementById("sensors-total").textContent = String(n);
    document.getElementById("vehicles-total").textContent = String(scene.vehicles.length);
    if (fit) fitAll();
  }

  function tipText(i, data) {
    const f = view ? view.disks[i].fraction : 0;
    return `${(f * data).toFixed(1)} of ${data} collected (${Math.round(100 * f)} %)`;
  }

  function tag(layer, vehicle) {
    const path = layer.getElement && layer.getElement(); // none on a canvas
    if (path) path.setAttribute("data-vehicle", String(vehicle));
  }

  function makeVehicle(v, add, tbody, renderer) {
    const route = add(L.polyline(v.route, {
      color: v.colour, weight: 2, dashArray: "6 6", className: "route route-current", renderer,
    }));
    tag(route, v.vehicle);
    const track = add(L.polyline([], {
      color: v.colour, weight: 3, className: "track", renderer,
    }));
    const target = L.circleMarker([0, 0], {
      radius: 7, color: v.colour, weight: 2, fill: false, className: "target",
    });
    const svg = document.createElementNS(SVG_NS, "svg");
    svg.setAttribute("width", "28");
    svg.setAttribute("height", "28");
    svg.setAttribute("viewBox", "-14 -14 28 28");
    const turn = document.createElementNS(SVG_NS, "g");
    const arrow = document.createElementNS(SVG_NS, "polygon");
    arrow.setAttribute("points", "0,-12 8,9 0,4 -8,9");
    arrow.setAttribute("fill", v.colour);
    arrow.setAttribute("stroke", "#000");
    arrow.setAttribute("stroke-width", "1");
    turn.appendChild(arrow);
    svg.appendChild(turn);
    const label = document.createElementNS(SVG_NS, "text");
    label.setAttribute("x", "10");
    label.setAttribute("y", "-8");
    label.textContent = String(v.sysid);
    svg.appendChild(label);
    const marker = L.marker(v.route[0] || [0, 0], {
      icon: L.divIcon({ className: "vehicle-icon", html: svg, iconSize: [28, 28] }),
      title: `vehicle ${v.vehicle} (sysid ${v.sysid})`,
    });
    const row = el("tr", { "data-vehicle": String(v.vehicle) });
    const swatch = el("span", { class: "swatch" });
    swatch.style.background = v.colour;
    const cells = {};
    const first = el("td");
    first.appendChild(swatch);
    row.appendChild(first);
    for (const name of ["name", "sysid", "mode", "armed", "battery", "item", "time", "sensors", "status"]) {
      cells[name] = row.appendChild(el("td", { class: name }));
    }
    cells.name.textContent = `${v.vehicle}`;
    cells.name.title = `vehicle ${v.vehicle}, MAVLink system id ${v.sysid}`;
    cells.sysid.textContent = `${v.sysid}`;
    cells.item.textContent = `- of ${v.items_total}`;
    cells.time.textContent = `- / ${seconds(v.expected_s ?? v.planned_s)}`;
    cells.sensors.textContent = `0 of ${v.sensors.length}`;
    cells.status.textContent = "not heard";
    row.addEventListener("click", () => select(v.vehicle));
    tbody.appendChild(row);
    return { info: v, routes: [route], track, target, marker, turn, row, cells, record: null,
      renderer };
  }

  // -- live state ----------------------------------------------------------------------------

  function applyVehicle(k, rec) {
    const v = view.vehicles[k];
    if (!v) return;
    v.record = rec;
    const c = v.cells;
    c.mode.textContent = rec.mode || "-";
    c.armed.textContent = rec.armed ? "armed" : "-";
    c.battery.textContent = rec.battery_pct === null ? "-" : `${rec.battery_pct} %`;
    // After landing some autopilots reset the current item: what was done is what counts then.
    const done = rec.landed ? rec.items_done : rec.item;
    c.item.textContent = `${done ?? "-"} of ${rec.items_total}`;
    c.time.textContent = `${seconds(rec.flown_s)} / ${seconds(rec.expected_s)}`;
    c.sensors.textContent = `${rec.sensors_done} of ${rec.sensors_planned}`;
    const silent = rec.heard && rec.silent_s !== null && rec.silent_s > SILENT_S;
    let status = rec.phase;
    if (!rec.heard) status = "not heard";
    else if (rec.out) status = `out: ${rec.out}`;
    else if (rec.landed) status = rec.at_base ? "landed" : "landed away";
    if (silent) {
      const ago = `last heard ${Math.round(rec.silent_s)} s ago`;
      status = rec.landed ? `${status}, ${ago}` : ago;
    }
    c.status.textContent = status;
    v.row.classList.toggle("silent", silent);
    v.row.classList.toggle("landed", !!rec.landed);
    if (rec.lat !== null && rec.lon !== null) {
      v.marker.setLatLng([rec.lat, rec.lon]);
      if (!map.hasLayer(v.marker)) { view.add(v.marker); }
      const icon = v.marker.getElement();
      icon.classList.toggle("silent", silent);
      icon.setAttribute("data-vehicle", String(k));
      icon.setAttribute("data-mode", rec.mode || "");
      icon.setAttribute("data-lat", String(rec.lat));
      icon.setAttribute("data-lon", String(rec.lon));
      v.turn.setAttribute("transform", `rotate(${rec.heading_deg || 0})`);
    }
    if (rec.target) {
      v.target.setLatLng(rec.target);
      if (!map.hasLayer(v.target)) view.add(v.target);
    } else if (map.hasLayer(v.target)) {
      map.removeLayer(v.target);
    }
    if (view.follow === k && rec.lat !== null) map.panTo([rec.lat, rec.lon], { animate: false });
  }

  function applyFractions(fractions) {
    for (const [i, f] of Object.entries(fractions)) {
      const d = view.disks[Number(i)];
      if (!d) continue;
      d.fraction = f;
      if (!d.disk) continue; // on the canvas: redrawn once below
      d.disk.setStyle({ fillColor: fillFor(f), color: f >= 1 ? "#2ca02c" : "#777" });
      if (d.path) d.path.setAttribute("data-fraction", f.toFixed(3));
    }
    if (view.canvas && Object.keys(fractions).length) view.canvas.redrawAll();
    view.collected = view.disks.filter((d) => d.fraction >= 1).length;
  }

  function applyTracks(tracks) {
    for (const [k, t] of Object.entries(tracks)) {
      const v = view.vehicles[k];
      if (!v) continue;
      // One redraw per delta: addLatLng redraws the whole track for every point, which at a
      // simulation's 400 fixes a second keeps a core busy (and starves the ground station).
      const points = t.reset ? [] : v.track.getLatLngs();
      for (const p of t.points) points.push(L.latLng(p[0], p[1]));
      v.track.setLatLngs(points);
    }
  }

  function applyRoutes(sets) {
    for (const set of sets) {
      for (const [k, route] of Object.entries(set.routes)) {
        const v = view.vehicles[k];
        if (!v) continue;
        for (const old of v.routes) {
          old.setStyle({ opacity: 0.25 });
          const path = old.getElement && old.getElement();
          if (path) {
            path.classList.remove("route-current");
            path.classList.add("route-old");
          }
        }
        const line = view.add(L.polyline(route, {
          color: v.info.colour, weight: 2, dashArray: "6 6", className: "route route-current",
          renderer: v.renderer,
        }));
        tag(line, k);
        v.routes.push(line);
      }
    }
  }

  function applyEvents(events) {
    const list = document.getElementById("events");
    for (const e of events) {
      const li = el("li", { class: e.kind });
      if (e.at_s !== null && e.at_s !== undefined) li.appendChild(el("span", { class: "at" }, clock(e.at_s)));
      li.appendChild(document.createTextNode(e.text));
      list.appendChild(li);
    }
  }

  function summarise() {
    document.getElementById("sensors-collected").textContent = String(view.collected);
    const landed = Object.values(view.vehicles).filter((v) => v.record && v.record.landed).length;
    document.getElementById("vehicles-landed").textContent = String(landed);
  }

  function apply(doc, fit) {
    if (doc.scene) drawScene(doc.scene, tiles, fit);
    if (!view) return;
    if (doc.clock) document.getElementById("clock").textContent = clock(doc.clock.t_s);
    applyFractions(doc.fractions || {});
    applyTracks(doc.tracks || {});
    applyRoutes(doc.routes || []);
    for (const [k, rec] of Object.entries(doc.vehicles || {})) applyVehicle(k, rec);
    applyEvents(doc.events || []);
    summarise();
  }

  // -- the user's side: select and follow, fit all ---------------------------------------------

  function select(k) {
    if (!view) return;
    view.follow = view.follow === k ? null : k;
    for (const [key, v] of Object.entries(view.vehicles)) {
      v.row.classList.toggle("selected", Number(key) === view.follow);
    }
    document.getElementById("following").textContent =
      view.follow ? `following vehicle ${view.follow}` : "";
    const rec = view.follow && view.vehicles[k].record;
    if (rec && rec.lat !== null) map.panTo([rec.lat, rec.lon]);
  }

  function fitAll() {
    if (!view) return;
    const points = [view.scene.base, ...view.scene.sensors.map((s) => [s[1], s[2]])];
    for (const v of Object.values(view.vehicles)) {
      if (v.record && v.record.lat !== null) points.push([v.record.lat, v.record.lon]);
    }
    map.fitBounds(L.latLngBounds(points).pad(0.08), { animate: false });
  }

  document.getElementById("fit").addEventListener("click", () => {
    if (view) { view.follow = null; select(null); }
    fitAll();
  });

  // -- a replay: the frames of a whole flight, shown at the slider's time ---------------------

  let replay = null;

  function showAt(t) {
    const r = replay;
    if (t < r.shown) r.next = 0; // back in time: drawn again from the first frame (the scene)
    while (r.next < r.frames.length && r.frames[r.next][0] <= t) {
      apply(r.frames[r.next][1], !r.fitted);
      r.fitted = true;
      r.next += 1;
    }
    r.shown = t;
    document.getElementById("slider").value = String(t);
    document.getElementById("clock").textContent = `${clock(t)} of ${clock(r.end)}`;
    window.ftpgcsUpdates += 1;
  }

  function startReplay(doc) {
    replay = { frames: doc.replay.frames, end: doc.replay.end_s, next: 0, shown: -1,
      fitted: false, timer: null };
    const slider = document.getElementById("slider");
    slider.max = String(replay.end);
    document.getElementById("replay").hidden = false;
    slider.addEventListener("input", () => { stop(); showAt(Number(slider.value)); });
    const play = document.getElementById("play");
    const stop = () => {
      if (replay.timer) clearInterval(replay.timer);
      replay.timer = null;
      play.textContent = "play";
    };
    play.addEventListener("click", () => {
      if (replay.timer) { stop(); return; }
      if (replay.shown >= replay.end) showAt(0);
      play.textContent = "pause";
      replay.timer = setInterval(() => {
        const speed = Number(document.getElementById("speed").value);
        const t = Math.min(replay.end, replay.shown + 0.1 * speed);
        showAt(t);
        if (t >= replay.end) stop();
      }, 100);
    });
    showAt(replay.end); // the outcome first; the slider goes back through the flight
  }

  // -- the stream --------------------------------------------------------------------------

  let tiles = null;

  function received(doc) {
    if (doc.tiles) tiles = doc.tiles;
    if (doc.replay) { if (!replay) startReplay(doc); return; }
    apply(doc, true);
    window.ftpgcsUpdates += 1;
  }
  const source = new EventSource("events");
  source.addEventListener("snapshot", (e) => received(JSON.parse(e.data)));
  source.addEventListener("delta", (e) => received(JSON.parse(e.data)));
})();
