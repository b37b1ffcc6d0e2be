/* Prints the sizes and offsets of the structs ode-sys passes by value, as the
 * C compiler sees them through /usr/include/ode. Compiled and run by
 * tests/layout.rs, which compares every line with Rust's view. */
#include <ode/ode.h>
#include <stddef.h>
#include <stdio.h>

#define SZ(T) printf("size %s %zu\n", #T, sizeof(T))
#define OF(T, f) printf("offset %s.%s %zu\n", #T, #f, offsetof(T, f))

int main(void) {
    printf("dreal %zu\n", sizeof(dReal));
    SZ(dMass); OF(dMass, mass); OF(dMass, c); OF(dMass, I);
    SZ(dContactGeom); OF(dContactGeom, pos); OF(dContactGeom, normal); OF(dContactGeom, depth);
    OF(dContactGeom, g1); OF(dContactGeom, g2); OF(dContactGeom, side1); OF(dContactGeom, side2);
    SZ(dSurfaceParameters); OF(dSurfaceParameters, mode); OF(dSurfaceParameters, mu);
    OF(dSurfaceParameters, mu2); OF(dSurfaceParameters, rho); OF(dSurfaceParameters, rho2);
    OF(dSurfaceParameters, rhoN); OF(dSurfaceParameters, bounce); OF(dSurfaceParameters, bounce_vel);
    OF(dSurfaceParameters, soft_erp); OF(dSurfaceParameters, soft_cfm); OF(dSurfaceParameters, motion1);
    OF(dSurfaceParameters, motion2); OF(dSurfaceParameters, motionN); OF(dSurfaceParameters, slip1);
    OF(dSurfaceParameters, slip2);
    SZ(dContact); OF(dContact, surface); OF(dContact, geom); OF(dContact, fdir1);
    SZ(dJointFeedback); OF(dJointFeedback, f1); OF(dJointFeedback, t1); OF(dJointFeedback, f2);
    OF(dJointFeedback, t2);
    printf("const dContactMu2 %d\n", (int)dContactMu2);
    printf("const dContactBounce %d\n", (int)dContactBounce);
    printf("const dContactSoftERP %d\n", (int)dContactSoftERP);
    printf("const dContactSoftCFM %d\n", (int)dContactSoftCFM);
    printf("const dContactApprox1 %d\n", (int)dContactApprox1);
    printf("const dParamLoStop %d\n", (int)dParamLoStop);
    printf("const dParamHiStop %d\n", (int)dParamHiStop);
    printf("const dParamVel %d\n", (int)dParamVel);
    printf("const dParamFMax %d\n", (int)dParamFMax);
    printf("const dParamCFM %d\n", (int)dParamCFM);
    printf("const dJointTypeContact %d\n", (int)dJointTypeContact);
    printf("const dAMotorUser %d\n", (int)dAMotorUser);
    return 0;
}
