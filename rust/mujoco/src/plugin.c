// The pneuctl.cylinder plugin's MuJoCo glue: the only code that reads
// mjModel/mjData fields, compiled against the vendored MuJoCo 3.3.7 headers.
// The physics is the Rust library's (src/lib.rs), called with plain numbers.
//
// MuJoCo's functions are looked up in the libmujoco already loaded by the
// process (dlopen with RTLD_NOLOAD of its versioned soname), not linked: the
// Python bindings load libmujoco privately (RTLD_LOCAL), so its symbols are
// not in the global scope a plain undefined reference would bind to. Only
// the exact version the headers describe is accepted: another MuJoCo's
// mjModel/mjData layout differs, and reading it would be undefined behaviour.

#define _GNU_SOURCE
#include <dlfcn.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <mujoco/mujoco.h>

// --- the Rust side (src/lib.rs) ---
typedef struct Cylinder Cylinder;
int pneuctl_mj_attribute_count(void);
const char* pneuctl_mj_attribute_name(int i);
int pneuctl_mj_nstate(void);
Cylinder* pneuctl_mj_new(const char* const* values, int n, char* err, size_t cap);
void pneuctl_mj_free(Cylinder* c);
int pneuctl_mj_actdim(const Cylinder* c);
int pneuctl_mj_is_force_mode(const Cylinder* c);
const char* pneuctl_mj_companion(Cylinder* c);
const char* pneuctl_mj_last_error(const Cylinder* c);
void pneuctl_mj_reset(mjtNum* state, int n);
void pneuctl_mj_advance(mjtNum* state, int n, mjtNum time);
int pneuctl_mj_act_dot(Cylinder* c, mjtNum time, mjtNum x, mjtNum v, mjtNum ctrl_a, mjtNum ctrl_b,
                       mjtNum* act, mjtNum* act_dot, int nact, mjtNum* state, int nstate);
mjtNum pneuctl_mj_force(Cylinder* c, mjtNum* act, int nact);

// --- MuJoCo's functions, from the running library ---
static struct {
  int (*version)(void);
  void (*default_plugin)(mjpPlugin*);
  int (*register_plugin)(const mjpPlugin*);
  const char* (*get_config)(const mjModel*, int, const char*);
  void (*warning)(const char*, ...);
  void (*error)(const char*, ...);
  int (*name2id)(const mjModel*, int, const char*);
  const char* (*id2name)(const mjModel*, int, int);
} mj;

// Why registration did not happen (read by pneuctl.mujoco.load_plugin); "" once registered.
static char g_status[512] = "not loaded yet";

const char* pneuctl_mj_status(void) { return g_status; }

// One instance on one mjData: the Rust physics and the two actuators it reads.
typedef struct {
  Cylinder* cyl;
  int actuator;   // the plugin actuator (valve a / F_d on its ctrl)
  int companion;  // the companion actuator (valve b / K_d on its ctrl)
} Instance;

static const char* actuator_name(const mjModel* m, int id) {
  const char* n = mj.id2name(m, mjOBJ_ACTUATOR, id);
  return n ? n : "(unnamed)";
}

static mjtNum clipped_ctrl(const mjModel* m, const mjData* d, int id) {
  mjtNum c = d->ctrl[id];
  if (m->actuator_ctrllimited[id]) {
    mjtNum lo = m->actuator_ctrlrange[2 * id], hi = m->actuator_ctrlrange[2 * id + 1];
    c = c < lo ? lo : (c > hi ? hi : c);
  }
  return c;
}

static int cyl_nstate(const mjModel* m, int instance) {
  (void)m;
  (void)instance;
  return pneuctl_mj_nstate();
}

static int cyl_init(const mjModel* m, mjData* d, int instance) {
  int n = pneuctl_mj_attribute_count();
  const char* values[64];
  if (n > 64) {
    mj.error("pneuctl.cylinder: internal: too many config keys");
    return -1;
  }
  for (int i = 0; i < n; i++) {
    values[i] = mj.get_config(m, instance, pneuctl_mj_attribute_name(i));
  }
  char err[1024] = "";
  Cylinder* cyl = pneuctl_mj_new(values, n, err, sizeof err);
  if (!cyl) {
    mj.error("pneuctl.cylinder: %s", err);
    return -1;
  }
  int actuator = -1;
  for (int i = 0; i < m->nu; i++) {
    if (m->actuator_plugin[i] == instance) {
      if (actuator != -1) {
        pneuctl_mj_free(cyl);
        mj.error("pneuctl.cylinder: plugin instance %d drives more than one actuator", instance);
        return -1;
      }
      actuator = i;
    }
  }
  if (actuator == -1) {
    pneuctl_mj_free(cyl);
    mj.error("pneuctl.cylinder: plugin instance %d is not on an actuator", instance);
    return -1;
  }
  int want = pneuctl_mj_actdim(cyl);
  if (m->actuator_actnum[actuator] != want) {
    int got = m->actuator_actnum[actuator];
    pneuctl_mj_free(cyl);
    mj.error("pneuctl.cylinder: actuator '%s' has actdim %d; write actdim=\"%d\" on it (p_a, p_b%s)",
             actuator_name(m, actuator), got, want,
             want == 4 ? " and the two lagged valve areas, with valve_time_constant" : "");
    return -1;
  }
  const char* cname = pneuctl_mj_companion(cyl);
  char fallback[512];
  if (!cname) {
    snprintf(fallback, sizeof fallback, "%s_b", actuator_name(m, actuator));
    cname = fallback;
  }
  int companion = mj.name2id(m, mjOBJ_ACTUATOR, cname);
  if (companion < 0 || companion == actuator) {
    pneuctl_mj_free(cyl);
    mj.error("pneuctl.cylinder: actuator '%s' needs a companion actuator named '%s' (its ctrl is valve b "
             "or K_d); add one (pneuctl.mujoco.add_cylinder does) or name it with the config key 'companion'",
             actuator_name(m, actuator), cname);
    return -1;
  }
  Instance* in = (Instance*)calloc(1, sizeof(Instance));
  if (!in) {
    pneuctl_mj_free(cyl);
    mj.error("pneuctl.cylinder: out of memory");
    return -1;
  }
  in->cyl = cyl;
  in->actuator = actuator;
  in->companion = companion;
  d->plugin_data[instance] = (uintptr_t)in;
  pneuctl_mj_reset(d->plugin_state + m->plugin_stateadr[instance], m->plugin_statenum[instance]);
  return 0;
}

static void cyl_destroy(mjData* d, int instance) {
  Instance* in = (Instance*)d->plugin_data[instance];
  if (in) {
    pneuctl_mj_free(in->cyl);
    free(in);
  }
  d->plugin_data[instance] = 0;
}

static void cyl_reset(const mjModel* m, mjtNum* plugin_state, void* plugin_data, int instance) {
  (void)plugin_data;
  pneuctl_mj_reset(plugin_state, m->plugin_statenum[instance]);
}

static void warn(const mjModel* m, const Instance* in, int flags, mjtNum time) {
  if (flags < 0) {
    mj.warning("pneuctl.cylinder (actuator '%s'): internal error at t = %g s; act_dot left as computed",
               actuator_name(m, in->actuator), time);
  } else if (flags) {
    mj.warning("pneuctl.cylinder (actuator '%s'): %s", actuator_name(m, in->actuator),
               pneuctl_mj_last_error(in->cyl));
  }
}

static void cyl_act_dot(const mjModel* m, mjData* d, int instance) {
  Instance* in = (Instance*)d->plugin_data[instance];
  if (!in) return;
  int a = in->actuator, adr = m->actuator_actadr[a], nact = m->actuator_actnum[a];
  int flags = pneuctl_mj_act_dot(in->cyl, d->time, d->actuator_length[a], d->actuator_velocity[a],
                                 clipped_ctrl(m, d, a), clipped_ctrl(m, d, in->companion), d->act + adr,
                                 d->act_dot + adr, nact, d->plugin_state + m->plugin_stateadr[instance],
                                 m->plugin_statenum[instance]);
  warn(m, in, flags, d->time);
}

static void cyl_compute(const mjModel* m, mjData* d, int instance, int capability_bit) {
  (void)capability_bit;
  Instance* in = (Instance*)d->plugin_data[instance];
  if (!in) return;
  int a = in->actuator;
  d->actuator_force[a] = pneuctl_mj_force(in->cyl, d->act + m->actuator_actadr[a], m->actuator_actnum[a]);
}

static void cyl_advance(const mjModel* m, mjData* d, int instance) {
  pneuctl_mj_advance(d->plugin_state + m->plugin_stateadr[instance], m->plugin_statenum[instance], d->time);
}

// The soname of the one MuJoCo these headers describe (3.3.7: mjVERSION_HEADER 337).
#define PNEUCTL_MJ_SONAME "libmujoco.so.3.3.7"
_Static_assert(mjVERSION_HEADER == 337, "the soname above names the headers' MuJoCo version");

void pneuctl_mj_register(void) {
  static const char* names[64];
  const char* soname = PNEUCTL_MJ_SONAME;
  void* lib = dlopen(soname, RTLD_NOW | RTLD_NOLOAD);
  if (!lib) {
    snprintf(g_status, sizeof g_status,
             "%s is not loaded in this process (pneuctl.cylinder is built for exactly that MuJoCo)", soname);
    return;
  }
  *(void**)&mj.version = dlsym(lib, "mj_version");
  *(void**)&mj.default_plugin = dlsym(lib, "mjp_defaultPlugin");
  *(void**)&mj.register_plugin = dlsym(lib, "mjp_registerPlugin");
  *(void**)&mj.get_config = dlsym(lib, "mj_getPluginConfig");
  *(void**)&mj.warning = dlsym(lib, "mju_warning");
  *(void**)&mj.error = dlsym(lib, "mju_error");
  *(void**)&mj.name2id = dlsym(lib, "mj_name2id");
  *(void**)&mj.id2name = dlsym(lib, "mj_id2name");
  if (!mj.version || !mj.default_plugin || !mj.register_plugin || !mj.get_config || !mj.warning || !mj.error ||
      !mj.name2id || !mj.id2name) {
    snprintf(g_status, sizeof g_status, "%s lacks a function the plugin needs", soname);
    return;
  }
  if (mj.version() != mjVERSION_HEADER) {
    snprintf(g_status, sizeof g_status, "MuJoCo %d is running; the plugin is built for %d", mj.version(),
             mjVERSION_HEADER);
    return;
  }
  int n = pneuctl_mj_attribute_count();
  if (n > 64) {
    snprintf(g_status, sizeof g_status, "internal: too many config keys");
    return;
  }
  for (int i = 0; i < n; i++) names[i] = pneuctl_mj_attribute_name(i);
  mjpPlugin p;
  mj.default_plugin(&p);
  p.name = "pneuctl.cylinder";
  p.capabilityflags |= mjPLUGIN_ACTUATOR;
  p.nattribute = n;
  p.attributes = names;
  p.nstate = cyl_nstate;
  p.init = cyl_init;
  p.destroy = cyl_destroy;
  p.reset = cyl_reset;
  p.compute = cyl_compute;
  p.advance = cyl_advance;
  p.actuator_act_dot = cyl_act_dot;
  if (mj.register_plugin(&p) < 0) {
    snprintf(g_status, sizeof g_status, "mjp_registerPlugin refused pneuctl.cylinder");
    return;
  }
  g_status[0] = '\0';
}
