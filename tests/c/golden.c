/*
 * Replays tests/golden/pipeline_vectors.csv through the C ABI (traction.h) and
 * compares every output with the independent NumPy reference
 * (tests/golden/pipeline_reference.py): reals to 1e-12 relative
 * (|got - want| <= 1e-12 * max(1, |want|)), NaN where NaN is expected, integers
 * (detector state, flags) exactly. Also checks the actuator contract on every
 * step: the voltage is finite and within +-wheel.voltage_limit.
 *
 * Case 0 runs every default (tr_pipeline_config_default: the traction controller
 * scaled from the wheel, the engagement slip max(0.1 |omega_ref|, its floor), a
 * low-pass on nu that cuts in 0.1 s and releases in 2 s): the replay also checks that it covers a traction loss handled by the traction
 * controller (the detector leaves grip and nu cuts at least half of the tracker's
 * torque). Case 2 is Table 2's explicit calibration, case 3 the defaults with peak
 * seeking.
 *
 * Build and run: tests/c/run.sh. Exit status 0 only if every step matches.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "traction.h"

#define TOL 1e-12
#define MAX_COLS 40
#define LINE_LEN 8192

/* The configurations of pipeline_reference.py's CASES. */
static int configure(int which, tr_pipeline_config *cfg) {
    if (tr_pipeline_config_default(cfg) != TR_OK) {
        return -1;
    }
    switch (which) {
    case 0: /* every default (traction scaled from the wheel) */
        return 0;
    case 2: /* Table 2's calibration (experiment 5) */
        cfg->slip_velocity.slip_inertia = 1.0;
        cfg->slip_velocity.decay_rate = 0.2;
        cfg->slip_velocity.epsilon = 5.0;
        cfg->slip_velocity.smoothing = 0.1;
        cfg->slip_velocity.release = 0.0;
        return 0;
    case 3: /* the defaults with peak seeking */
        cfg->slip_velocity.peak_seeking = 1;
        cfg->slip_velocity.seek_window = 0.3;
        cfg->slip_velocity.seek_rate = 2.0;
        return 0;
    case 1: /* modified filter, output feedback, 12-bit counter, measured voltage, no traction */
        cfg->filter.variant = TR_FILTER_MODIFIED;
        cfg->tracker = TR_TRACKER_OUTPUT_FEEDBACK;
        cfg->encoder.counter_bits = 12;
        cfg->voltage_source = TR_VOLTAGE_MEASURED;
        cfg->traction = TR_TRACTION_NONE;
        return 0;
    default:
        return -1;
    }
}

/* Split `line` at commas in place; returns the number of fields. */
static int split(char *line, char **fields, int max) {
    int n = 0;
    char *p = line;
    while (n < max) {
        fields[n++] = p;
        p = strchr(p, ',');
        if (p == NULL) {
            break;
        }
        *p++ = '\0';
    }
    return n;
}

static int column(char **names, int n, const char *name) {
    int i;
    for (i = 0; i < n; ++i) {
        if (strcmp(names[i], name) == 0) {
            return i;
        }
    }
    fprintf(stderr, "golden: column %s missing\n", name);
    exit(2);
}

static double num(const char *s) { return strtod(s, NULL); }

static double max_err = 0.0;

/* 1 if `got` matches `want` within TOL (NaN matches NaN). */
static int same(double got, double want) {
    double err;
    if (isnan(want)) {
        return isnan(got);
    }
    if (isnan(got) || isinf(got) != isinf(want)) {
        return 0;
    }
    if (isinf(want)) {
        return got == want;
    }
    err = fabs(got - want) / (fabs(want) > 1.0 ? fabs(want) : 1.0);
    if (err > max_err) {
        max_err = err;
    }
    return err <= TOL;
}

int main(int argc, char **argv) {
    const char *path = argc > 1 ? argv[1] : "tests/golden/pipeline_vectors.csv";
    static char header[LINE_LEN];
    static char line[LINE_LEN];
    char *names[MAX_COLS];
    char *f[MAX_COLS];
    int ncols;
    int c_case, c_step, c_dt, c_kind, c_counts, c_angle, c_accel, c_pitch, c_u, c_th, c_om, c_ac;
    int c_out[16];
    static const char *outs[16] = {"theta",          "omega_measured", "omega",
                                   "ground_speed",   "alpha",          "alpha_dot",
                                   "disturbance",    "velocity",       "acceleration",
                                   "state",          "state_changed",  "tracker_torque",
                                   "traction_torque", "torque",        "voltage",
                                   "flags"};
    static tr_pipeline wheel; /* static placement: no heap anywhere */
    tr_pipeline_config cfg;
    tr_config_error err;
    int current = -1;
    long passed = 0, failed = 0, reported = 0;
    long loss_step = -1;   /* case 0: first step out of grip */
    double best_cut = 0.0; /* case 0: largest -nu/|tau| out of grip */
    int i;
    FILE *fp = fopen(path, "r");

    if (fp == NULL) {
        fprintf(stderr, "golden: cannot open %s\n", path);
        return 2;
    }
    if (fgets(header, sizeof header, fp) == NULL) {
        fprintf(stderr, "golden: empty file\n");
        return 2;
    }
    header[strcspn(header, "\r\n")] = '\0';
    ncols = split(header, names, MAX_COLS);
    c_case = column(names, ncols, "case");
    c_step = column(names, ncols, "step");
    c_dt = column(names, ncols, "dt");
    c_kind = column(names, ncols, "position_kind");
    c_counts = column(names, ncols, "counts");
    c_angle = column(names, ncols, "angle");
    c_accel = column(names, ncols, "accel");
    c_pitch = column(names, ncols, "pitch");
    c_u = column(names, ncols, "applied_voltage");
    c_th = column(names, ncols, "theta_ref");
    c_om = column(names, ncols, "omega_ref");
    c_ac = column(names, ncols, "accel_ref");
    for (i = 0; i < 16; ++i) {
        c_out[i] = column(names, ncols, outs[i]);
    }

    while (fgets(line, sizeof line, fp) != NULL) {
        tr_pipeline_input in;
        tr_pipeline_output o;
        double got[16], want[16];
        int which, step, bad = 0;
        tr_status st;

        line[strcspn(line, "\r\n")] = '\0';
        if (line[0] == '\0') {
            continue;
        }
        if (split(line, f, MAX_COLS) != ncols) {
            fprintf(stderr, "golden: malformed row\n");
            return 2;
        }
        which = atoi(f[c_case]);
        step = atoi(f[c_step]);
        if (which != current) {
            if (configure(which, &cfg) != 0) {
                fprintf(stderr, "golden: unknown case %d\n", which);
                return 2;
            }
            st = tr_pipeline_init(&wheel, &cfg, &err);
            if (st != TR_OK) {
                fprintf(stderr, "golden: init case %d: %s (%s)\n", which, tr_status_message(st),
                        err.message);
                return 2;
            }
            current = which;
        }
        in.position_kind = (uint32_t)atoi(f[c_kind]);
        in.counts = (int64_t)strtoll(f[c_counts], NULL, 10);
        in.angle = num(f[c_angle]);
        in.accel = num(f[c_accel]);
        in.pitch = num(f[c_pitch]);
        in.applied_voltage = num(f[c_u]);
        in.theta_ref = num(f[c_th]);
        in.omega_ref = num(f[c_om]);
        in.accel_ref = num(f[c_ac]);
        st = tr_pipeline_step(&wheel, &in, num(f[c_dt]), &o);
        if (st != TR_OK) {
            fprintf(stderr, "golden: step %d: %s\n", step, tr_status_message(st));
            return 2;
        }
        got[0] = o.theta;
        got[1] = o.omega_measured;
        got[2] = o.omega;
        got[3] = o.ground_speed;
        got[4] = o.alpha;
        got[5] = o.alpha_dot;
        got[6] = o.disturbance;
        got[7] = o.velocity;
        got[8] = o.acceleration;
        got[9] = (double)o.state;
        got[10] = (double)o.state_changed;
        got[11] = o.tracker_torque;
        got[12] = o.traction_torque;
        got[13] = o.torque;
        got[14] = o.voltage;
        got[15] = (double)o.flags;
        for (i = 0; i < 16; ++i) {
            int ok;
            want[i] = num(f[c_out[i]]);
            ok = (i == 9 || i == 10 || i == 15) ? got[i] == want[i] : same(got[i], want[i]);
            if (!ok) {
                bad = 1;
                if (reported < 20) {
                    fprintf(stderr, "case %d step %d %s: got %.17g want %.17g\n", which, step,
                            outs[i], got[i], want[i]);
                    ++reported;
                }
            }
        }
        if (which == 0 && o.state != TR_STATE_GRIP) {
            if (loss_step < 0) {
                loss_step = step;
            }
            if (fabs(o.tracker_torque) > 0.1) {
                double cut = -o.traction_torque / fabs(o.tracker_torque);
                if (cut > best_cut) {
                    best_cut = cut;
                }
            }
        }
        if (!isfinite(o.voltage) || fabs(o.voltage) > cfg.wheel.voltage_limit) {
            fprintf(stderr, "case %d step %d: voltage %g breaks the actuator contract\n", which,
                    step, o.voltage);
            bad = 1;
        }
        if (bad) {
            ++failed;
        } else {
            ++passed;
        }
    }
    fclose(fp);
    printf("golden: %ld steps, largest relative error %.3g (tolerance %.0e)\n", passed + failed,
           max_err, TOL);
    if (loss_step < 0 || best_cut < 0.5) {
        fprintf(stderr,
                "golden: case 0 (defaults) does not show a traction loss handled by the traction "
                "controller (first step out of grip %ld, largest cut %.0f%% of tau)\n",
                loss_step, 100.0 * best_cut);
        ++failed;
    } else {
        printf("golden: case 0 (defaults) leaves grip at step %ld, the traction controller cuts "
               "up to %.0f%% of tau\n",
               loss_step, 100.0 * best_cut);
    }
    printf("%ld passed, %ld failed\n", passed, failed);
    return failed == 0 && passed > 0 ? 0 : 1;
}
