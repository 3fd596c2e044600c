import Foundation

@testable import SmartPoserKit

/// Synthetic side-by-side and T-pose samples (a test helper): both devices held nearly still (attitudes
/// within 0.6 deg of identity, a few mg of user acceleration), so the watch's x axis (the forearm) is
/// horizontal at T-pose and every sample is an inlier until a test spoils some.
struct CalibrationSamples {
    var stillPhone: [DeviceSample]
    var stillWatch: [DeviceSample]
    var tposePhone: [DeviceSample]
    var tposeWatch: [DeviceSample]

    init(count: Int = 40) {
        func series(_ start: Double, _ seed: Double) -> [DeviceSample] {
            (0..<count).map { k in
                let u = Double(k) + seed
                let axis = Vec3(cos(u), sin(u), 0.3)
                let h = 0.6 * sin(1.7 * u) * .pi / 360
                let v = axis * (sin(h) / axis.norm)
                let a = Vec3(0.003 * sin(2.3 * u), 0.002 * cos(1.1 * u), -0.004 * sin(0.7 * u))
                return DeviceSample(timestamp: start + 0.04 * Double(k), attitude: Quaternion(x: v.x, y: v.y, z: v.z, w: cos(h)),
                                    userAccelerationG: a)
            }
        }
        stillPhone = series(0, 0.1)
        stillWatch = series(0.01, 0.5)
        tposePhone = series(4, 0.9)
        tposeWatch = series(4.01, 1.3)
    }

    /// `q` turned by `degrees` about the device's x axis.
    static func turned(_ q: Quaternion, degrees: Double) -> Quaternion {
        let h = degrees * .pi / 360, rx = sin(h), rw = cos(h)
        return Quaternion(x: q.w * rx + q.x * rw, y: q.y * rw + q.z * rx,
                          z: q.z * rw - q.y * rx, w: q.w * rw - q.x * rx)
    }

    /// The samples `indices` of `samples` turned by `degrees`.
    static func turning(_ samples: [DeviceSample], _ indices: [Int], degrees: Double) -> [DeviceSample] {
        var out = samples
        for i in indices { out[i].attitude = turned(out[i].attitude, degrees: degrees) }
        return out
    }

    func calibrate(outliers: inout CalibrationOutliers) throws -> Calibration {
        try Calibration.calibrate(stillPhone: stillPhone, stillWatch: stillWatch, tposePhone: tposePhone,
                                  tposeWatch: tposeWatch, outliers: &outliers)
    }

    func calibrate() throws -> Calibration {
        var outliers = CalibrationOutliers()
        return try calibrate(outliers: &outliers)
    }

    /// One phase's samples into a session, tagged with it (phone and watch interleaved).
    func push(_ phase: CalibrationPhase, into session: SmartPoserSession) {
        let (phone, watch) = phase == .still ? (stillPhone, stillWatch) : (tposePhone, tposeWatch)
        for (p, w) in zip(phone, watch) {
            session.push(phone: p, phase: phase.livePhase)
            session.push(watch: w, phase: phase.livePhase)
        }
    }
}
