"""Records MetaDrive's vehicle responses and fits the native vehicle model's constants to them.

    SAFE_EMBED_PYTHON=... $SAFE_EMBED_PYTHON scripts/calibrate_dynamics.py record   # writes the data file
    python3 scripts/calibrate_dynamics.py fit                                      # prints the constants

``record`` drives MetaDrive's default car (through ``safe_embed.metadrive``, the paper's setup) on
a long obstacle-free eight-lane straight (starting in the middle, so that turns stay on the road), each protocol from a fresh reset, and writes
``scripts/data/metadrive-<version>-dynamics.json``: for every protocol its actions and the car's
speed (km/h), heading (rad) and position after each 0.1 s step. Protocols:

* ``throttle-<a>``: constant throttle ``a`` from rest;
* ``coast-<v>`` / ``brake-<b>-<v>``: full throttle up to ``v`` km/h, then throttle 0 (coasting)
  or ``-b`` (braking) until the car stops;
* ``steer-<s>-<v>``: full throttle up to ``v`` km/h, then steering ``s`` with throttle 0.05.

* ``zigzag-<s>-<p>-<v>-<t>``: full throttle up to ``v`` km/h, then steering ``+s`` and ``-s``
  alternately for ``p`` steps each, with throttle ``t``;
* ``noise-<sigma>-<v>-<t>``: the same with Gaussian steering (std ``sigma``, clipped to ±1; the
  steering of a noisy policy);
* ``bias-<m>-<sigma>-<v>-<k>``: full throttle up to ``v`` km/h, then 30 steps of steering
  ``m`` plus Gaussian noise (std ``sigma``, clipped; ``k`` numbers four draws) with throttle ½:
  a noisy policy holding a curve.

``fit`` (numpy only, no MetaDrive needed) reads that file and prints what
``crates/drive/src/vehicle.rs`` uses: the acceleration per unit throttle, the coasting
deceleration, the braking deceleration at each brake level, the steering model's yaw-rate
gain, understeer and lateral-acceleration limit, and — fitted together by simulating the native
model (``native_trace``) on the steering, zigzag and noise protocols with the constants above —
the yaw rate's time constant and the tyre-scrub model's three constants. Run it again after ``record`` with another MetaDrive version
to recalibrate.
"""

import json
import math
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
DT = 0.1
WHEELBASE = 2.469
MAX_STEER = math.radians(40.0)
STEER_DELAY_SUBSTEPS = 2  # crates/drive/src/vehicle.rs: the yaw dynamics see a new steering late

STRAIGHT = {
    "name": "calibration", "lanes": 8, "lane_width": 3.5, "horizon": 5000,
    "spawn": {"lane": 4, "s": 5.0, "speed_kmh": 0.0},
    "block": [{"type": "straight", "length": 1500.0}],
}


def protocols():
    """(name, actions, speed to reach first with full throttle or None)."""
    out = []
    for a in [1.0, 0.6, 0.3, 0.1, 0.03]:
        out.append(("throttle-%g" % a, [[0.0, a]] * 80, None))
    for v in [20.0, 60.0]:
        out.append(("coast-%g" % v, [[0.0, 0.0]] * 60, v))
    for b in [0.02, 0.05, 0.1, 0.2, 0.35, 0.5, 0.75, 1.0]:
        for v in [30.0, 60.0]:
            out.append(("brake-%g-%g" % (b, v), [[0.0, -b]] * 80, v))
    for s in [0.03, 0.1, 0.2, 0.4, -0.1]:
        for v in [15.0, 30.0, 50.0]:
            out.append(("steer-%g-%g" % (s, v), [[s, 0.05]] * 15, v))
    for s in [0.1, 0.3, 0.6, 1.0]:
        for period in [1, 3]:
            for v in [30.0, 60.0]:
                for t in [1.0, 0.0]:
                    zigzag = [[s if (i // period) % 2 == 0 else -s, t] for i in range(40)]
                    out.append(("zigzag-%g-%d-%g-%g" % (s, period, v, t), zigzag, v))
    rng = np.random.default_rng(0)
    for sigma in [0.3, 1.0]:
        for v in [30.0, 60.0]:
            for t in [1.0, 0.5]:
                noise = [[round(float(np.clip(rng.normal(0.0, sigma), -1.0, 1.0)), 4), t]
                         for _ in range(40)]
                out.append(("noise-%g-%g-%g" % (sigma, v, t), noise, v))
    # A steering held on average but jittering, as a noisy policy's does in a curve.
    rng = np.random.default_rng(1)
    for mean in [0.05, 0.1, -0.1]:
        for sigma in [0.3, 0.6]:
            for v in [25.0, 45.0]:
                for rep in range(4):
                    jitter = [[round(float(np.clip(mean + rng.normal(0.0, sigma), -1.0, 1.0)), 4),
                               0.5] for _ in range(30)]
                    out.append(("bias-%g-%g-%g-%d" % (mean, sigma, v, rep), jitter, v))
    return out


def record():
    sys.path.insert(0, str(HERE.parent / "python"))
    from metadrive.version import VERSION
    from safe_embed.metadrive import make_paper_env

    env = make_paper_env(STRAIGHT, out_of_road_done=False)
    md = env.env
    runs = []
    for name, actions, reach in protocols():
        md.reset(seed=0)
        car = md.agent
        steps = []
        if reach is not None:
            while car.speed_km_h < reach:
                md.step(np.array([0.0, 1.0], dtype=np.float32))
        start = {"speed_kmh": float(car.speed_km_h), "heading": float(car.heading_theta),
                 "x": float(car.position[0]), "y": float(car.position[1])}
        for a in actions:
            md.step(np.array(a, dtype=np.float32))
            steps.append([round(float(car.speed_km_h), 4), round(float(car.heading_theta), 6),
                          round(float(car.position[0]), 4), round(float(car.position[1]), 4)])
            if name.startswith(("coast", "brake")) and car.speed_km_h < 0.5:
                break
        runs.append({"name": name, "start": start, "actions": actions[:len(steps)],
                     "steps": steps})
        print(name, "from %.1f km/h:" % start["speed_kmh"], "%d steps" % len(steps), file=sys.stderr)
    env.close()
    path = HERE / "data" / ("metadrive-%s-dynamics.json" % VERSION)
    path.parent.mkdir(exist_ok=True)
    path.write_text(json.dumps({"metadrive": VERSION, "dt": DT, "columns": [
        "speed_kmh", "heading", "x", "y"], "runs": runs}, separators=(",", ":")) + "\n")
    print("wrote", path, file=sys.stderr)


def fit(path=None):
    if path is None:
        path = sorted((HERE / "data").glob("metadrive-*-dynamics.json"))[-1]
    data = json.loads(Path(path).read_text())
    runs = {r["name"]: r for r in data["runs"]}

    def speeds(run):
        return np.array([run["start"]["speed_kmh"]] + [s[0] for s in run["steps"]]) / 3.6

    # Throttle: a = k * throttle, whatever the speed (no drag term: MetaDrive's Bullet car has none).
    ks = []
    for name, run in runs.items():
        if name.startswith("throttle-"):
            a = float(name.split("-")[1])
            v = speeds(run)
            moving = v[1:] < 79.0 / 3.6
            ks.append(np.mean(np.diff(v)[moving]) / DT / a)
    accel = float(np.median(ks))
    print("ACCEL_PER_THROTTLE = %.4f   # m/s² per unit throttle (%s)" % (
        accel, ", ".join("%.3f" % k for k in ks)))

    def decel(run):
        v = speeds(run)
        d = -np.diff(v) / DT
        keep = v[1:] > 1.0  # leave out the last step into the stop
        d = d[1:][keep[1:]] if len(d) > 2 else d
        return float(np.median(d)) if len(d) else float("nan")

    coast = [decel(runs[n]) for n in runs if n.startswith("coast-")]
    print("COAST_DECEL = %.4f        # m/s² at throttle 0 (%s)" % (
        float(np.mean(coast)), ", ".join("%.3f" % c for c in coast)))
    levels = sorted({float(n.split("-")[1]) for n in runs if n.startswith("brake-")})
    table = []
    for b in levels:
        ds = [decel(runs[n]) for n in runs if n.startswith("brake-%g-" % b)]
        table.append((b, float(np.mean(ds))))
    print("BRAKE_TABLE = [" + ", ".join("(%.2f, %.3f)" % t for t in table) + "]   # (brake, m/s²)")

    # Steering: steady yaw rate = gain(v) * kinematic yaw rate; first-order response time tau.
    rows = []
    for name, run in runs.items():
        if not name.startswith("steer-"):
            continue
        s = float(name.split("-")[1]) if not name.startswith("steer--") else -float(name.split("-")[2])
        h = np.array([run["start"]["heading"]] + [st[1] for st in run["steps"]])
        v = speeds(run)
        yaw = np.diff(np.unwrap(h)) / DT
        d = s * MAX_STEER
        beta = math.atan(0.5 * math.tan(d))
        kin = v[1:] * math.cos(beta) * math.tan(d) / WHEELBASE
        steady = slice(6, None)
        gain = float(np.mean(yaw[steady] / kin[steady]))
        # Response: the share of the steady yaw rate reached after 1, 2, 3 steps.
        rise = yaw[:4] / (gain * kin[:4])
        rows.append((s, float(v[0] * 3.6), gain, rise))
        print("  steer %+.2f at %4.1f km/h: yaw-rate gain %.3f, rise %s" % (
            s, v[0] * 3.6, gain, np.round(rise, 2)))
    # Gain at low speed and understeer, gain = g0 / (1 + K v²), from the small steering inputs
    # (far from the friction limit): least squares on 1/gain = 1/g0 + (K/g0) v².
    small = [r for r in rows if abs(r[0]) <= 0.1]
    vv = np.array([(r[1] / 3.6) ** 2 for r in small])
    inv = np.array([1.0 / r[2] for r in small])
    slope, intercept = np.polyfit(vv, inv, 1)
    g0, k_us = 1.0 / intercept, slope / intercept
    print("YAW_GAIN = %.4f        # steady yaw rate / kinematic at low speed" % g0)
    print("UNDERSTEER = %.6f   # s²/m²: yaw rate = gain · kinematic / (1 + K v²)" % k_us)
    # Friction limit: the largest steady lateral acceleration v · yaw rate of the large inputs.
    lat = []
    for name, run in runs.items():
        if name.startswith("steer-0.4-"):
            h = np.array([run["start"]["heading"]] + [st[1] for st in run["steps"]])
            v = speeds(run)
            yaw = np.diff(np.unwrap(h)) / DT
            lat.append(float(np.max(np.abs(v[1:] * yaw))))
    print("LATERAL_LIMIT = %.3f     # m/s²: largest v · yaw rate (%s)" % (
        max(lat), ", ".join("%.2f" % a for a in lat)))
    model = {"accel": accel, "coast": float(np.mean(coast)), "gain": g0, "understeer": k_us,
             "lateral": max(lat)}
    fit_response(runs, model)


def native_trace(run, model, params):
    """Speed (km/h), heading, x and y after each step of the native vehicle model
    (crates/drive/src/vehicle.rs, without braking) replaying ``run``'s actions from its start,
    with ``params = (tau, C_s, mu_f, s_f)``: the yaw rate's time constant and the tyre scrub's
    three constants."""
    tau, stiffness, grip, share = params
    v, psi = run["start"]["speed_kmh"] / 3.6, run["start"]["heading"]
    x, y = run["start"].get("x", 0.0), run["start"].get("y", 0.0)
    yaw, h, previous = 0.0, DT / 5, 0.0
    follow = 1.0 - math.exp(-h / tau)
    out = []
    for steer, throttle in run["actions"]:
        d = steer * MAX_STEER
        sin_d, cos_d = math.sin(d), math.cos(d)
        for i in range(5):
            tan_d = math.tan(previous if i < STEER_DELAY_SUBSTEPS else d)
            cos_b0 = math.cos(math.atan(0.5 * tan_d))
            if throttle > 0 and v <= 80.0 / 3.6:
                accel = throttle * model["accel"]
            else:
                accel = -model["coast"] if v > 0 else 0.0
            tan_eff, scrub = tan_d, 0.0
            if v >= 0.5:
                k = yaw * WHEELBASE * (1 + model["understeer"] * v * v) / (model["gain"] * v)
                k = min(max(k, -1.9), 1.9)
                tan_eff = k / math.sqrt(1 - 0.25 * k * k)
                norm = math.sqrt(1 + tan_eff * tan_eff)
                sin_a = sin_d / norm - cos_d * tan_eff / norm
                demand = stiffness * v * abs(sin_a)
                scrub = math.copysign(min(demand, grip), sin_a) * sin_d
                if demand > grip and throttle > 0:
                    scrub += share * (1 - grip / demand) * throttle * model["accel"]
            target = model["gain"] * v * cos_b0 * tan_d / (
                WHEELBASE * (1 + model["understeer"] * v * v))
            if v * abs(target) > model["lateral"]:
                target *= model["lateral"] / (v * abs(target))
            yaw += (target - yaw) * follow
            direction = psi + math.atan(0.5 * tan_eff)
            x += v * math.cos(direction) * h
            y += v * math.sin(direction) * h
            psi += yaw * h
            v = max(0.0, v + (accel - scrub) * h)
        previous = d
        out.append((v * 3.6, psi, x, y))
    return np.array(out)


def fit_response(runs, model):
    """The yaw rate's time constant and the tyre-scrub constants that bring the native model
    closest to MetaDrive on the steering, zigzag and noise protocols: the sum of the RMS errors
    of speed (km/h), heading (rad, × 20) and position (m), minimised by a coordinate search
    (each constant in turn on a shrinking grid)."""
    chosen = [r for n, r in runs.items() if n.startswith(("steer-", "zigzag-", "noise-"))]
    recorded = []
    for r in chosen:
        md = np.array(r["steps"], dtype=float)
        md[:, 1] = np.unwrap(md[:, 1])
        recorded.append(md)

    def errors(params):
        out = []
        for r, md in zip(chosen, recorded):
            nat = native_trace(r, model, params)
            out.append((np.mean((nat[:, 0] - md[:, 0]) ** 2), np.mean((nat[:, 1] - md[:, 1]) ** 2),
                        np.mean(np.sum((nat[:, 2:] - md[:, 2:]) ** 2, axis=1))))
        return np.sqrt(np.mean(np.array(out), axis=0))

    def score(params):
        speed, heading, position = errors(params)
        return speed + 20.0 * heading + position

    params, spans = [0.15, 7.0, 5.0, 0.5], [0.08, 4.0, 2.0, 0.3]
    for _ in range(5):
        for i in range(4):
            grid = params[i] + spans[i] * np.linspace(-1.0, 1.0, 9)
            grid = grid[grid > 0.005]
            scores = [score(params[:i] + [g] + params[i + 1:]) for g in grid]
            params[i] = float(grid[int(np.argmin(scores))])
            spans[i] *= 0.4
    without = [params[0], 0.0, 0.0, 0.0]
    print("YAW_RESPONSE_S = %.4f    # s: time constant of the yaw rate (after a %d-substep delay)"
          % (params[0], STEER_DELAY_SUBSTEPS))
    print("SCRUB_STIFFNESS = %.3f    # 1/s: front lateral demand per unit slip speed" % params[1])
    print("FRONT_GRIP = %.3f         # m/s²: largest front lateral force per unit mass" % params[2])
    print("FRONT_DRIVE_SHARE = %.3f  # engine share lost while the front tyres slide" % params[3])
    print("  RMS error over %d protocols: speed %.2f km/h, heading %.3f rad, position %.2f m"
          " (without the scrub: %.2f, %.3f, %.2f)" % (len(chosen), *errors(params), *errors(without)))
    # Not fitted, reported: a held steering with noise on it (a noisy policy in a curve).
    held = [(n, r) for n, r in runs.items() if n.startswith("bias-")]
    for sigma in sorted({n.split("-")[-3] for n, _ in held}):
        excess = []
        for name, run in held:
            if name.split("-")[-3] != sigma:
                continue
            mean = float(name[len("bias-"):].rsplit("-", 3)[0])
            turned_md = np.unwrap([run["start"]["heading"]] + [st[1] for st in run["steps"]])
            turned_md = turned_md[-1] - turned_md[0]
            turned = native_trace(run, model, params)[-1, 1] - run["start"]["heading"]
            excess.append(math.copysign(1.0, mean) * (turned - turned_md))
        print("  held steering + noise std %s over 3 s: the model turns %.3f ± %.3f rad more than"
              " MetaDrive towards the held side (%d runs)" % (
                  sigma, np.mean(excess), np.std(excess) / math.sqrt(len(excess)), len(excess)))


if __name__ == "__main__":
    if len(sys.argv) < 2 or sys.argv[1] not in ("record", "fit"):
        sys.exit("usage: calibrate_dynamics.py record | fit [DATA.json]")
    if sys.argv[1] == "record":
        record()
    else:
        fit(sys.argv[2] if len(sys.argv) > 2 else None)
