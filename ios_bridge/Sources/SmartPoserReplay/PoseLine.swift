import SmartPoserKit

/// One printed pose: a JSON line with the conformance fixture's pose keys (`frame_index`, `timestamp`,
/// `ready`, `joints_m`: shoulder, elbow, wrist x y z in metres, `distance_m`).
enum PoseLine {
    static func json(_ p: Pose) -> String {
        let joints = (p.shoulder.array + p.elbow.array + p.wrist.array).map { "\($0)" }.joined(separator: ",")
        return "{\"frame_index\":\(p.frameIndex),\"timestamp\":\(p.timestamp),\"ready\":\(p.ready),\"joints_m\":[\(joints)],\"distance_m\":\(p.distance)}"
    }
}
