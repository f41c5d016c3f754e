//@ Struct members of the plant part of an instance (codegen/fmu_plant.py): the plant
//@ vector P, the sub-step constants K and the sensor constants S (their lengths: the fields
//@ n_plant, n_const, n_sensor from throttlelab.plant), the sub-step h the constants K were
//@ filled for (-1: none yet) and the state (current, speed, angle, LuGre bristle).
    double P[@n_plant@];
    double K[@n_const@];
    double S[@n_sensor@];
    double h;
    double x_i, x_w, x_th, x_z;
