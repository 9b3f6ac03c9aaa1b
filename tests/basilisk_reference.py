"""Run Basilisk's albedo module (``bsk`` on PyPI) as an independent implementation to check ours.

Only used by the tests and the benchmark, and only when Basilisk is installed. The geometry is
given in the planet-fixed frame: the planet at the origin with an identity J2000-to-fixed DCM,
the spacecraft body frame equal to it (sigma_BN = 0), so instrument normals are planet-fixed too.
"""

import time

import numpy as np


def available():
    import importlib.util
    try:
        return importlib.util.find_spec("Basilisk.simulation.albedo") is not None
    except ModuleNotFoundError:
        return False


class BasiliskAlbedo:
    """One Basilisk simulation holding an albedo module with the given instruments and map."""

    def __init__(self, normals, fov, data_dir=None, file_name=None, average=None):
        from Basilisk.architecture import messaging
        from Basilisk.simulation import albedo
        from Basilisk.utilities import SimulationBaseClass, macros

        self._messaging = messaging
        self._macros = macros
        self.sim = SimulationBaseClass.SimBaseClass()
        process = self.sim.CreateNewProcess("albedo_check")
        process.addTask(self.sim.CreateNewTask("task", macros.sec2nano(1.0)))
        self.module = albedo.Albedo()
        self.module.ModelTag = "albedo"
        self._sc = messaging.SCStatesMsgPayload()
        self._sc.sigma_BN = [0.0, 0.0, 0.0]
        self._sc.r_BN_N = [7e6, 0.0, 0.0]
        self.sc_msg = messaging.SCStatesMsg().write(self._sc)
        self._sun = messaging.SpicePlanetStateMsgPayload()
        self._sun.PlanetName = "sun"
        self._sun.PositionVector = [1.5e11, 0.0, 0.0]
        self.sun_msg = messaging.SpicePlanetStateMsg().write(self._sun)
        earth = messaging.SpicePlanetStateMsgPayload()
        earth.PlanetName = "earth"
        earth.PositionVector = [0.0, 0.0, 0.0]
        earth.J20002Pfix = np.eye(3).tolist()
        self.earth_msg = messaging.SpicePlanetStateMsg().write(earth)
        self.module.spacecraftStateInMsg.subscribeTo(self.sc_msg)
        self.module.sunPositionInMsg.subscribeTo(self.sun_msg)
        if average is not None:
            self.module.addPlanetandAlbedoAverageModel(self.earth_msg, float(average), 180, 360)
        else:
            self.module.addPlanetandAlbedoDataModel(self.earth_msg, str(data_dir) + "/", file_name)
        fovs = np.broadcast_to(np.asarray(fov, dtype=float), (len(normals),))
        for n, f in zip(normals, fovs):
            config = albedo.instConfig_t()
            config.fov = float(f)
            config.nHat_B = [float(v) for v in n]
            config.r_IB_B = [0.0, 0.0, 0.0]
            self.module.addInstrumentConfig(config)
        self.n = len(normals)
        self.sim.AddModelToTask("task", self.module)
        self.sim.InitializeSimulation()
        self._time = 0

    def ratio(self, r_sc, r_sun):
        """(k,) Basilisk's albedoAtInstrument for a spacecraft at ``r_sc`` and the sun at ``r_sun``."""
        self._sc.r_BN_N = [float(v) for v in r_sc]
        self.sc_msg.write(self._sc, self._time)
        self._sun.PositionVector = [float(v) for v in r_sun]
        self.sun_msg.write(self._sun, self._time)
        self._time += self._macros.sec2nano(1.0)
        self.sim.ConfigureStopTime(self._time)
        self.sim.ExecuteSimulation()
        return np.array([self.module.albOutMsgs[i].read().albedoAtInstrument
                         for i in range(self.n)])

    def seconds_per_call(self, r_sc, r_sun, calls=20):
        t0 = time.perf_counter()
        for _ in range(calls):
            self.ratio(r_sc, r_sun)
        return (time.perf_counter() - t0) / calls
