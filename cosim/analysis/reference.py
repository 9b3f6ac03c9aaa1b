"""The paper's own numbers, in one place (Cilden-Guler, Schaub, Hajiyev, Kaymaz, "Attitude
Estimation with Albedo Interference on Sun Sensor Measurements"): what our results are set beside.
Facts from the paper's tables and text; nothing here is computed."""

#: the paper's numbers (Cilden-Guler et al., Table 4 and Table 5)
PAPER_TABLE4 = {  # name: (model only Ref 1, Ref 2, estimation Ref 1, Ref 2)
    "Model 1": (0.1201, 0.0902, 0.0028, 0.0027), "Model 2": (0.0395, 0.0216, 0.0028, 0.0027),
    "Model 3": (0.0991, 0.0612, 0.0028, 0.0027), "Model 4": (0.0277, 0.0647, 0.0028, 0.0027),
    "Model 5": (0.0897, 0.1274, 0.0028, 0.0027), "AR Model": (None, None, 0.0094, 0.0111),
}
PAPER_TABLE5 = {  # (sensors, correction, method): mean attitude error [deg]
    ("tam_css", "model4", "svd"): 1.87, ("tam_css", "model4", "svd_ekf"): 0.58,
    ("tam_css", "model4", "ekf"): 0.54, ("tam_css", "ar", "svd"): 2.35,
    ("tam_css", "ar", "svd_ekf"): 1.45, ("tam_css", "ar", "ekf"): 1.09,
    ("css", "model4", "ekf"): 2.45, ("css", "ar", "ekf"): 1.92,
}

PAPER_TABLE6 = {  # (sensors, method): (Model 4, AR) attitude NRMS [%]
    ("tam_css", "svd"): (1.20, 1.82), ("tam_css", "svd_ekf"): (0.53, 1.01),
    ("tam_css", "ekf"): (0.38, 0.38), ("css", "ekf"): (2.34, 1.70),
}
#: Sec. V.A, Fig. 15: standard deviation over longitude of the face-4 CSS-1 albedo current [A] on
#: the latitudes 60 N, 30 N, 0, 30 S, 60 S (sweeps.LATITUDES)
PAPER_STD = {"clear": (0.018, 0.006, 0.004, 0.012, 0.018),
             "all": (0.017, 0.005, 0.014, 0.011, 0.018)}
