/// What a pose model gives for one frame: the 9 joint values (shoulder, elbow, wrist XYZ) and the corrected
/// phone-watch distance, both in arm-span units (`PoseDecoding` turns them into metres).
public typealias ModelOutput = (joints: [Double], distance: Double)
