/// How many samples a calibration left out, per phase and device (runtime_ref `calibrate(outliers=)`, whose
/// keys are "still_phone", "still_watch", "tpose_phone", "tpose_watch").
public struct CalibrationOutliers: Equatable, Codable, Sendable {
    public var stillPhone = 0
    public var stillWatch = 0
    public var tposePhone = 0
    public var tposeWatch = 0

    public init(stillPhone: Int = 0, stillWatch: Int = 0, tposePhone: Int = 0, tposeWatch: Int = 0) {
        self.stillPhone = stillPhone
        self.stillWatch = stillWatch
        self.tposePhone = tposePhone
        self.tposeWatch = tposeWatch
    }

    /// Every sample left out.
    public var total: Int { stillPhone + stillWatch + tposePhone + tposeWatch }

    /// Keyed as runtime_ref spells them, the zero counts left out (as its session's `calibration_outliers`).
    public var byKey: [String: Int] {
        ["still_phone": stillPhone, "still_watch": stillWatch, "tpose_phone": tposePhone, "tpose_watch": tposeWatch]
            .filter { $0.value != 0 }
    }

    public static func + (a: CalibrationOutliers, b: CalibrationOutliers) -> CalibrationOutliers {
        CalibrationOutliers(stillPhone: a.stillPhone + b.stillPhone, stillWatch: a.stillWatch + b.stillWatch,
                            tposePhone: a.tposePhone + b.tposePhone, tposeWatch: a.tposeWatch + b.tposeWatch)
    }
}
