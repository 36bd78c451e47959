/*
 * winglap_example.c -- evaluate the exported wing aero and vehicle dynamics at the baseline.
 *
 * Links only the C written by `winglap export-c --out DIR` (libwinglap.a, no CasADi):
 *
 *     winglap export-c --out build/winglap-c
 *     make -C examples/c EXPORT=$PWD/build/winglap-c
 *     examples/c/winglap_example
 *
 * For every exported aero model it evaluates, at the baseline design and one fixed node
 * (state, control, curvature printed first), the wing aero and its Jacobian, the car aero,
 * the node dynamics dx/ds with the path constraints and dt/ds, and the Jacobians of dx/ds;
 * then the model-independent node with the car aero of that model. Every number is printed
 * as "<tag> <index> <value>" with %.17g (round-trip exact), so a program can read it back.
 */
#include <stdio.h>

#include "winglap.h"

/* the node the example evaluates: a car at 60 m/s in a 150-m left-hand corner */
static const double X[WINGLAP_NX] = {0.5, 0.01, 60.0, 0.3, 0.4};  /* n, xi, vx, vy, r */
static const double U[WINGLAP_NU] = {0.02, 1000.0};              /* delta, Fx */
static const double KAPPA = 1.0 / 150.0;                           /* 1/m */

static void print_vec(const char* model, const char* what, const double* v, int n) {
  int i;
  for (i = 0; i < n; ++i) printf("%s.%s %d %.17g\n", model, what, i, v[i]);
}

static int check(int status, const char* model, const char* what) {
  if (status != 0) fprintf(stderr, "winglap_example: %s %s failed (status %d)\n", model, what, status);
  return status != 0;
}

int main(void) {
  const double* theta = winglap_theta_baseline;
  int m, i, failed = 0;
  for (i = 0; i < WINGLAP_N_THETA; ++i)
    printf("input.theta %d %.17g  # %s [%s]\n", i, theta[i], winglap_theta_names[i], winglap_theta_units[i]);
  print_vec("input", "x", X, WINGLAP_NX);
  print_vec("input", "u", U, WINGLAP_NU);
  print_vec("input", "kappa", &KAPPA, 1);

  for (m = 0; m < winglap_n_models; ++m) {
    const winglap_model* md = &winglap_models[m];
    double aero[3], aero2[3], jac[3 * WINGLAP_N_THETA], car[3];
    double dx[WINGLAP_NX], path[3], dt_ds, A[25], B[10], dk[5], dth[5 * WINGLAP_N_THETA];
    double dx2[WINGLAP_NX], path2[3], dt2, A2[25], B2[10], dk2[5], da[15];

    failed |= check(md->wing_aero(theta, aero), md->name, "wing_aero");
    failed |= check(md->wing_aero_jac(theta, aero2, jac), md->name, "wing_aero_jac");
    failed |= check(md->car_aero(theta, car), md->name, "car_aero");
    failed |= check(md->car_node(X, U, KAPPA, theta, dx, path, &dt_ds), md->name, "car_node");
    failed |= check(md->car_node_jac(X, U, KAPPA, theta, dx2, A, B, dk, dth), md->name, "car_node_jac");
    print_vec(md->name, "wing_aero", aero, 3);
    print_vec(md->name, "wing_aero_jac", jac, 3 * WINGLAP_N_THETA);
    printf("%s.L_over_D 0 %.17g\n", md->name, aero[0] / aero[1]);
    print_vec(md->name, "car_aero", car, 3);
    print_vec(md->name, "car_node.dx_ds", dx, WINGLAP_NX);
    print_vec(md->name, "car_node.path", path, 3);
    print_vec(md->name, "car_node.dt_ds", &dt_ds, 1);
    print_vec(md->name, "car_node_jac.A", A, 25);
    print_vec(md->name, "car_node_jac.B", B, 10);
    print_vec(md->name, "car_node_jac.dkappa", dk, 5);
    print_vec(md->name, "car_node_jac.dtheta", dth, 5 * WINGLAP_N_THETA);

    /* the same node through the model-independent dynamics, fed with this model's car aero */
    failed |= check(winglap_vehicle_node(X, U, KAPPA, car, dx2, path2, &dt2), md->name, "vehicle_node");
    failed |= check(winglap_vehicle_node_jac(X, U, KAPPA, car, dx2, A2, B2, dk2, da), md->name, "vehicle_node_jac");
    print_vec(md->name, "vehicle_node.dx_ds", dx2, WINGLAP_NX);
    print_vec(md->name, "vehicle_node.path", path2, 3);
    print_vec(md->name, "vehicle_node.dt_ds", &dt2, 1);
    print_vec(md->name, "vehicle_node_jac.daero", da, 15);
  }
  return failed;
}
